// Ground-truth writer: one JSON object per line (format: docs/simulator.md#truth-file).
// Thread-safe: cameras and the drive sampler write from their own threads.
#pragma once

#include <array>
#include <cstdint>
#include <fstream>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "sim/render.hpp"
#include "sim/rig_sim.hpp"

namespace ptz::sim {

inline constexpr int kTruthFormatVersion = 1;

struct FrameTruthRecord {
  std::string camera;
  std::uint64_t frame_index = 0;    // per camera, from 0
  std::uint64_t frame_id = 0;       // GigE Vision block id (real-time mode), = frame_index otherwise
  double t_mid_s = 0.0;             // exposure mid-point, scenario time
  std::int64_t exposure_mid_ns = 0; // steady_clock ns (real time) or virtual ns
  double exposure_s = 0.0;
  std::uint64_t hash = 0;           // frame_hash() of the frame bytes
  std::vector<TargetTruth> targets;
  // Both gimbals' true joint angles at t_mid_s ([0] master, [1] slave), sampled by the caller with
  // sample_gimbal_joints() while it holds rig.mutex(): the joint history is stepped by other
  // threads (drive loop, the other camera), so the writer must not read it.
  std::array<core::JointAngles, 2> gimbal_joints{};
  // The slave lens's true zoom position at t_mid_s (sample_slave_zoom(), same lock); written as
  // "slave_zoom" only when the scenario has a slave zoom drive.
  std::optional<double> slave_zoom;
};

// Both gimbals' joint angles at scenario time t_s, for FrameTruthRecord::gimbal_joints. The caller
// holds rig.mutex() (or is the only thread touching the rig).
std::array<core::JointAngles, 2> sample_gimbal_joints(const RigSim& rig, double t_s);
// The slave's zoom position at t_s when the scenario has a slave zoom drive, else nullopt.
std::optional<double> sample_slave_zoom(const RigSim& rig, double t_s);

// FNV-1a 64-bit hash of a byte buffer (frame hashes in truth files and determinism tests).
std::uint64_t fnv1a64(const std::uint8_t* data, size_t size);
// Fast frame hash (FNV-1a-style over 64-bit words, host byte order): truth files, determinism.
std::uint64_t frame_hash(const std::uint8_t* data, size_t size);

class TruthWriter {
 public:
  // Opens (truncates) `path`; throws std::runtime_error naming it when that fails. Writes a header.
  TruthWriter(const std::string& path, const Scenario& scenario);
  // Poses from frame.gimbal_joints through the rig's (immutable) kinematics; never touches the
  // rig's joint history or drives, so it needs no lock beyond its own.
  void write_frame(const FrameTruthRecord& frame, const RigSim& rig);
  void write_drive(const std::string& drive, double t_s, double true_rad, double encoder_rad,
                   double velocity_rad_s);
  void write_event(double t_s, const std::string& what);
  void flush();

 private:
  const Scenario* scenario_;
  std::ofstream out_;
  std::mutex mutex_;
};

}  // namespace ptz::sim
