#include "calibration/pointing_file.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "calibration/json_reader.hpp"
#include "calibration/session_common.hpp"
#include "core/angles.hpp"

namespace ptz::calibration {
namespace {

using nlohmann::json;

json vec(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

json matrix_json(const Eigen::Matrix3d& m) {
  json a = json::array();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) a.push_back(m(r, c));
  return a;
}

json grid_json(const core::LutGrid& g) {
  return {{"pan_min_rad", g.pan_min_rad},     {"pan_step_rad", g.pan_step_rad},
          {"pan_count", g.pan_count},         {"tilt_min_rad", g.tilt_min_rad},
          {"tilt_step_rad", g.tilt_step_rad}, {"tilt_count", g.tilt_count}};
}

json lut_error_json(const core::LutErrorModel& e) {
  return {{"on_plane_rms_rad", e.on_plane_rms_rad},
          {"baseline_m", e.baseline_m},
          {"plane_range_m", e.plane_range_m}};
}

json camera_json(const core::CameraModel& cam) {
  const core::Pinhole& p = cam.pinhole();
  json j = {
      {"width", cam.width()}, {"height", cam.height()}, {"fx", p.fx}, {"fy", p.fy}, {"cx", p.cx},
      {"cy", p.cy},           {"skew", p.skew}};
  if (const auto* bc = dynamic_cast<const core::BrownConradyCamera*>(&cam)) {
    const auto& d = bc->distortion();
    j["model"] = "brown_conrady";
    j["k1"] = d.k1;
    j["k2"] = d.k2;
    j["k3"] = d.k3;
    j["p1"] = d.p1;
    j["p2"] = d.p2;
  } else if (const auto* kb = dynamic_cast<const core::KannalaBrandtCamera*>(&cam)) {
    const auto& d = kb->distortion();
    j["model"] = "kannala_brandt";
    j["k1"] = d.k1;
    j["k2"] = d.k2;
    j["k3"] = d.k3;
    j["k4"] = d.k4;
  } else {
    throw std::runtime_error("pointing file: unsupported camera model type");
  }
  return j;
}

json offsets_json(const core::GimbalOffsets& o) {
  return {{"pan_zero_rad", o.pan_zero_rad},
          {"tilt_zero_rad", o.tilt_zero_rad},
          {"pan_axis_tilt_x_rad", o.pan_axis_tilt_x_rad},
          {"pan_axis_tilt_y_rad", o.pan_axis_tilt_y_rad},
          {"tilt_axis_skew_rad", o.tilt_axis_skew_rad},
          {"camera_offset_m", vec(o.camera_offset_m)},
          {"camera_roll_rad", o.camera_roll_rad},
          {"camera_pitch_rad", o.camera_pitch_rad},
          {"camera_yaw_rad", o.camera_yaw_rad}};
}

json gimbal_json(const core::GimbalKinematics& g) {
  const Eigen::Quaterniond q(g.world_from_base().linear());
  const auto& l = g.limits();
  return {{"world_from_base",
           {{"quaternion_wxyz", json::array({q.w(), q.x(), q.y(), q.z()})},
            {"translation_m", vec(g.world_from_base().translation())}}},
          {"offsets", offsets_json(g.offsets())},
          {"limits",
           {{"pan_min_rad", l.pan_min_rad},
            {"pan_max_rad", l.pan_max_rad},
            {"tilt_min_rad", l.tilt_min_rad},
            {"tilt_max_rad", l.tilt_max_rad},
            {"pan_continuous", l.pan_continuous}}}};
}

json stats_json(const ResidualStats& s) {
  return {{"rms_mrad", s.rms_rad * 1e3},
          {"max_mrad", s.max_rad * 1e3},
          {"count", s.count},
          {"failed", s.failed}};
}

// ---- reading, with errors naming the key path

using core::kPi;
constexpr double kMaxBaseOffsetM = 1e5;  // a gimbal base 100 km from the rig's origin
constexpr double kMaxRangeM = 1e7;

struct Reader : JsonReader {
  using JsonReader::JsonReader;
  std::vector<Eigen::Matrix3d> nodes(const json& j, const std::string& p, int count) const {
    const json& a = at(j, "nodes", p);
    if (!a.is_array() || static_cast<int>(a.size()) != count) {
      fail(p + "nodes", "expected " + std::to_string(count) + " node matrices");
    }
    std::vector<Eigen::Matrix3d> out(a.size());
    for (size_t k = 0; k < a.size(); ++k) {
      if (!a[k].is_array() || a[k].size() != 9) {
        fail(p + "nodes[" + std::to_string(k) + "]", "not 9 numbers (row-major 3x3)");
      }
      for (int e = 0; e < 9; ++e) {
        const json& v = a[k][static_cast<size_t>(e)];
        if (!v.is_number()) fail(p + "nodes[" + std::to_string(k) + "]", "not 9 numbers");
        // Pixels to radians or unit directions: elements are far below 1e6 (h33 = 1 or |H| = 1).
        if (!(std::abs(v.get<double>()) <= 1e6)) {
          fail(p + "nodes[" + std::to_string(k) + "]", "an element beyond 1e6");
        }
        out[k](e / 3, e % 3) = v.get<double>();
      }
    }
    return out;
  }
  core::LutErrorModel lut_error(const json& j, const std::string& p) const {
    const json& e = at(j, "error", p);
    core::LutErrorModel m;
    m.on_plane_rms_rad = num_in(e, "on_plane_rms_rad", p + "error.", 0.0, kPi);
    m.baseline_m = num_in(e, "baseline_m", p + "error.", 0.0, kMaxBaseOffsetM);
    m.plane_range_m = num_in(e, "plane_range_m", p + "error.", 0.0, kMaxRangeM);
    return m;
  }
  std::shared_ptr<const core::CameraModel> camera(const json& j, const std::string& p) const {
    int w = 0, h = 0;
    at(j, "skew", p);  // required here (optional in pairs.json)
    const core::Pinhole ph = pinhole(j, j, p, p, &w, &h);
    const json& model = at(j, "model", p);
    if (model == "brown_conrady") {
      core::BrownConrady d;
      d.k1 = coefficient(j, "k1", p, false);
      d.k2 = coefficient(j, "k2", p, false);
      d.k3 = coefficient(j, "k3", p, false);
      d.p1 = coefficient(j, "p1", p, false);
      d.p2 = coefficient(j, "p2", p, false);
      return std::make_shared<core::BrownConradyCamera>(w, h, ph, d);
    }
    if (model == "kannala_brandt") {
      core::KannalaBrandt d;
      d.k1 = coefficient(j, "k1", p, false);
      d.k2 = coefficient(j, "k2", p, false);
      d.k3 = coefficient(j, "k3", p, false);
      d.k4 = coefficient(j, "k4", p, false);
      return std::make_shared<core::KannalaBrandtCamera>(w, h, ph, d);
    }
    fail(p + "model", "unknown camera model (brown_conrady | kannala_brandt)");
  }
  core::GimbalKinematics gimbal(const json& j, const std::string& p) const {
    const json& wb = at(j, "world_from_base", p);
    const json& q = at(wb, "quaternion_wxyz", p + "world_from_base.");
    if (!q.is_array() || q.size() != 4 ||
        !std::all_of(q.begin(), q.end(), [](const json& v) { return v.is_number(); }))
      fail(p + "world_from_base.quaternion_wxyz", "not 4 numbers");
    const Eigen::Quaterniond quat(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(),
                                  q[3].get<double>());
    // Written as a unit quaternion: another norm is a damaged file, not a rotation.
    if (!(std::abs(quat.norm() - 1.0) <= 1e-6)) {
      fail(p + "world_from_base.quaternion_wxyz", "not a unit quaternion");
    }
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = quat.normalized().toRotationMatrix();
    pose.translation() = vec3(wb, "translation_m", p + "world_from_base.");
    if (!(pose.translation().cwiseAbs().maxCoeff() <= kMaxBaseOffsetM)) {
      fail(p + "world_from_base.translation_m", "farther than 100 km from the rig's origin");
    }
    const json& o = at(j, "offsets", p);
    const std::string po = p + "offsets.";
    // Mounting offsets are small angles and centimetres; an angle beyond pi or a camera 10 m
    // from its axes is damage.
    auto angle = [&](const char* key) { return num_in(o, key, po, -kPi, kPi); };
    core::GimbalOffsets off;
    off.pan_zero_rad = angle("pan_zero_rad");
    off.tilt_zero_rad = angle("tilt_zero_rad");
    off.pan_axis_tilt_x_rad = angle("pan_axis_tilt_x_rad");
    off.pan_axis_tilt_y_rad = angle("pan_axis_tilt_y_rad");
    off.tilt_axis_skew_rad = angle("tilt_axis_skew_rad");
    off.camera_offset_m = vec3(o, "camera_offset_m", po);
    if (!(off.camera_offset_m.cwiseAbs().maxCoeff() <= 10.0)) {
      fail(po + "camera_offset_m", "more than 10 m from the gimbal's axes");
    }
    off.camera_roll_rad = angle("camera_roll_rad");
    off.camera_pitch_rad = angle("camera_pitch_rad");
    off.camera_yaw_rad = angle("camera_yaw_rad");
    const json& l = at(j, "limits", p);
    const std::string pl = p + "limits.";
    core::JointLimits lim;
    lim.pan_min_rad = num(l, "pan_min_rad", pl);
    lim.pan_max_rad = num(l, "pan_max_rad", pl);
    lim.tilt_min_rad = num_in(l, "tilt_min_rad", pl, -kPi, kPi);
    lim.tilt_max_rad = num_in(l, "tilt_max_rad", pl, -kPi, kPi);
    if (!(lim.pan_min_rad < lim.pan_max_rad)) fail(pl + "pan_max_rad", "not above pan_min_rad");
    if (!(lim.tilt_min_rad < lim.tilt_max_rad)) fail(pl + "tilt_max_rad", "not above tilt_min_rad");
    const json& cont = at(l, "pan_continuous", pl);
    if (!cont.is_boolean()) fail(pl + "pan_continuous", "not a boolean");
    lim.pan_continuous = cont.get<bool>();
    return core::GimbalKinematics(pose, off, lim);
  }
};

}  // namespace

json report_to_json(const CalibrationReport& r) {
  json cands = json::array();
  for (const auto& c : r.candidates) {
    json j = {{"model", core::to_string(c.kind)},
              {"fitted", c.fitted},
              {"training", stats_json(c.training)},
              {"held_out", stats_json(c.held_out)},
              {"fit_ms", c.fit_ms},
              {"memory_bytes", c.memory_bytes},
              {"within_budget", c.within_budget}};
    if (!c.error.empty()) j["error"] = c.error;
    cands.push_back(j);
  }
  return {{"correspondences", r.correspondences},
          {"budget_mrad", r.budget_rad * 1e3},
          {"recommended", core::to_string(r.recommended)},
          {"recommended_within_budget", r.recommended_within_budget},
          {"reason", r.reason},
          {"candidates", cands}};
}

json calibration_to_json(const PointingCalibration& cal) {
  json models = json::object();
  if (cal.homography_lut) {
    const auto& m = *cal.homography_lut;
    json nodes = json::array();
    for (const auto& h : m.nodes()) nodes.push_back(matrix_json(h));
    models["HomographyLut"] = {{"grid", grid_json(m.grid())},
                               {"nodes", nodes},
                               {"error", lut_error_json(m.error_model())}};
  }
  if (cal.direction_lut) {
    const auto& m = *cal.direction_lut;
    json nodes = json::array();
    for (const auto& h : m.nodes()) nodes.push_back(matrix_json(h));
    json j = {{"grid", grid_json(m.grid())},
              {"nodes", nodes},
              {"error", lut_error_json(m.error_model())},
              {"interpolation", m.interpolation() == core::DirectionLut::Interpolation::kDirection
                                    ? "direction"
                                    : "elements"}};
    j["master_camera"] = m.master_camera() ? camera_json(*m.master_camera()) : json(nullptr);
    models["DirectionLut"] = j;
  }
  if (cal.rig_model) {
    const auto& m = *cal.rig_model;
    models["RigModel"] = {
        {"master_camera", camera_json(m.master_camera())},
        {"master", gimbal_json(m.rig().master)},
        {"slave", gimbal_json(m.rig().slave)},
        {"plane", {{"normal", vec(m.plane().normal)}, {"offset_m", m.plane().offset_m}}},
        {"error",
         {{"on_plane_rms_rad", m.error_model().on_plane_rms_rad},
          {"off_plane_rms_rad", m.error_model().off_plane_rms_rad}}}};
  }
  json references = json::array();
  for (const auto& c : cal.reference_pairs) {
    references.push_back(correspondence_json(c));
  }
  json doc = {{"format", kPointingFileFormat},
              {"version", kPointingFileVersion},
              {"model", core::to_string(cal.report.recommended)},
              {"models", models},
              {"report", report_to_json(cal.report)},
              {"reference_pairs", references}};
  if (!cal.rig_name.empty()) {
    doc["rig"] = {{"name", cal.rig_name}, {"created_utc", cal.created_utc}, {"source", cal.source}};
  }
  return doc;
}

void save_pointing_calibration(const PointingCalibration& cal, const std::string& path) {
  write_json_atomic(path, calibration_to_json(cal));
}

namespace {

// One model of the "models" object; core's constructors throw std::invalid_argument.
std::shared_ptr<const core::PointingMap> build_model(const Reader& rd, core::PointingModelKind kind,
                                                     const json& m, const std::string& p) {
  switch (kind) {
    case core::PointingModelKind::kHomographyLut: {
      const core::LutGrid g = rd.grid(rd.at(m, "grid", p), p + "grid.");
      return std::make_shared<core::HomographyLut>(g, rd.nodes(m, p, g.node_count()),
                                                   rd.lut_error(m, p));
    }
    case core::PointingModelKind::kDirectionLut: {
      const core::LutGrid g = rd.grid(rd.at(m, "grid", p), p + "grid.");
      const json& interp = rd.at(m, "interpolation", p);
      if (interp != "direction" && interp != "elements") {
        rd.fail(p + "interpolation", "must be \"direction\" or \"elements\"");
      }
      const json& cam = rd.at(m, "master_camera", p);
      return std::make_shared<core::DirectionLut>(
          g, rd.nodes(m, p, g.node_count()), rd.lut_error(m, p),
          interp == "direction" ? core::DirectionLut::Interpolation::kDirection
                                : core::DirectionLut::Interpolation::kElements,
          cam.is_null() ? nullptr : rd.camera(cam, p + "master_camera."));
    }
    case core::PointingModelKind::kRigModel: {
      core::Rig rig;
      rig.master = rd.gimbal(rd.at(m, "master", p), p + "master.");
      rig.slave = rd.gimbal(rd.at(m, "slave", p), p + "slave.");
      const json& pl = rd.at(m, "plane", p);
      core::Plane plane;
      plane.normal = rd.vec3(pl, "normal", p + "plane.");
      plane.offset_m = rd.num_in(pl, "offset_m", p + "plane.", -kMaxRangeM, kMaxRangeM);
      const json& e = rd.at(m, "error", p);
      core::RigErrorModel em;
      em.on_plane_rms_rad = rd.num_in(e, "on_plane_rms_rad", p + "error.", 0.0, kPi);
      em.off_plane_rms_rad = rd.num_in(e, "off_plane_rms_rad", p + "error.", 0.0, kPi);
      return std::make_shared<core::RigModel>(
          rig, rd.camera(rd.at(m, "master_camera", p), p + "master_camera."), plane, em);
    }
  }
  rd.fail(p, "unknown model");
}

}  // namespace

LoadedPointing pointing_from_json(const json& doc, const std::string& where) {
  const Reader rd{where};
  if (!doc.is_object() || !doc.contains("format") || doc["format"] != kPointingFileFormat) {
    rd.fail("format", std::string("not a ") + kPointingFileFormat + " document");
  }
  const int version = rd.integer(doc, "version", "");
  if (version < 1 || version > kPointingFileVersion) {
    rd.fail("version", "unsupported version " + std::to_string(version) + " (this build reads 1.." +
                           std::to_string(kPointingFileVersion) + ")");
  }
  const json& model_name = rd.at(doc, "model", "");
  const auto kind = model_name.is_string()
                        ? core::pointing_model_kind_from_string(model_name.get<std::string>())
                        : std::nullopt;
  if (!kind) rd.fail("model", "must be HomographyLut, DirectionLut or RigModel");
  const json& models = rd.at(doc, "models", "");
  if (!models.is_object()) rd.fail("models", "not an object");
  rd.at(models, core::to_string(*kind), "models.");  // the model the file selects is there
  LoadedPointing out;
  out.kind = *kind;
  if (doc.contains("report")) out.report = doc["report"];
  if (doc.contains("reference_pairs")) {
    const json& refs = doc["reference_pairs"];
    if (!refs.is_array()) rd.fail("reference_pairs", "not an array");
    for (size_t k = 0; k < refs.size(); ++k) {
      const std::string rp = "reference_pairs[" + std::to_string(k) + "].";
      Correspondence c = rd.correspondence(refs[k], rp);
      c.zoom = rd.num(refs[k], "zoom", rp);
      out.reference_pairs.push_back(c);
    }
  }
  // Every model in the file is built, the selected one kept: damage in any part of the document
  // refuses it, not only in the part the daemon uses today.
  for (const auto& [name, m] : models.items()) {
    const auto model_kind = core::pointing_model_kind_from_string(name);
    if (!model_kind) rd.fail("models." + name, "not HomographyLut, DirectionLut or RigModel");
    const std::string p = "models." + name + ".";
    std::shared_ptr<const core::PointingMap> map;
    try {
      map = build_model(rd, *model_kind, m, p);
    } catch (const std::invalid_argument& e) {
      rd.fail(p, e.what());
    }
    if (*model_kind == *kind) out.map = map;
  }
  return out;
}

LoadedPointing load_pointing_calibration(const std::string& path) {
  return pointing_from_json(read_json_file(path), path);
}

}  // namespace ptz::calibration
