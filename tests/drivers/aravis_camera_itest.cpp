// drivers::aravis::AravisCamera against real GigE Vision on loopback: Aravis's ArvGvFakeCamera
// serves GVCP/GVSP in this process, inside a private network namespace per test (see
// tests/support/netns.hpp), so cameras get their own addresses and never meet other tests' ports.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <memory>
#include <thread>

#include "drivers/aravis/aravis_camera.hpp"
#include "tests/support/gv_fake_camera.hpp"
#include "tests/support/netns.hpp"

namespace ptz::drivers::aravis {
namespace {

using namespace std::chrono_literals;
using test::GvFakeCamera;

constexpr TimeNs kTakeTimeoutNs = 2'000'000'000;
constexpr const char* kMasterAddress = "127.0.0.1";
constexpr const char* kSlaveAddress = "127.0.0.2";

// Runs `body` in a forked child inside a private network namespace; gtest failures inside it are
// printed by the child and reported here through its exit code.
void run_isolated(const std::function<void()>& body) {
  const test::NetnsRun run = test::run_in_private_netns([&] {
    body();
    return ::testing::Test::HasFailure() ? 1 : 0;
  });
  if (!run.available) GTEST_SKIP() << run.why;
  EXPECT_EQ(run.exit_code, 0) << "test body failed inside its network namespace (messages above) "
                              << run.why;
}

AravisCameraOptions small_options(const std::string& serial) {
  AravisCameraOptions o;
  o.name = "test-" + serial;
  o.serial = serial;
  o.region_width = 256;
  o.region_height = 128;
  o.frame_rate_hz = 100.0;
  o.exposure_s = 0.001;
  o.packet_size_bytes = 8192;
  return o;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

TEST(AravisCameraItest, StreamsFramesWithMonotonicIdsAcrossThe16BitWrap) {
  run_isolated([] {
    GvFakeCamera fake(kMasterAddress, "MONO1");
    AravisCameraOptions o = small_options("MONO1");
    o.frame_rate_hz = 200.0;  // the fake's 16-bit block ids wrap within a few hundred frames
    AravisCamera camera(o);
    camera.configure();
    EXPECT_EQ(camera.state(), CameraState::kConfigured);
    EXPECT_EQ(camera.device_address(), kMasterAddress);
    EXPECT_EQ(camera.packet_size_bytes(), 8192) << "fake camera cannot negotiate: fallback size";
    camera.activate();
    Frame frame;
    std::uint64_t last_id = 0, last_stamp = 0;
    int taken = 0;
    const auto t0 = std::chrono::steady_clock::now();
    while (taken < 400 && seconds_since(t0) < 10.0) {
      const CycleResult r = camera.take_latest(&frame, kTakeTimeoutNs);
      ASSERT_TRUE(r.is_ok()) << r.error;
      ASSERT_EQ(frame.width, 256);
      ASSERT_EQ(frame.height, 128);
      ASSERT_EQ(frame.data.size(), 256u * 128u);
      EXPECT_EQ(frame.format, PixelFormat::kMono8);
      const std::uint64_t stamp = GvFakeCamera::stamp_of(frame.data.data());
      if (taken > 0) {
        ASSERT_GT(frame.frame_id, last_id);
        // The id advances exactly as the renderings do: the data belongs to this id.
        EXPECT_EQ(frame.frame_id - last_id, stamp - last_stamp);
      }
      EXPECT_GT(frame.device_timestamp_ns, 0);
      EXPECT_GT(frame.received_ns, 0);
      last_id = frame.frame_id;
      last_stamp = stamp;
      ++taken;
    }
    EXPECT_GE(taken, 400);
    EXPECT_GT(last_id, 300u) << "ids ran through the fake's 16-bit wrap monotonically";
    const CameraCounters c = camera.counters();
    EXPECT_GE(c.completed, static_cast<std::uint64_t>(taken));
    EXPECT_EQ(c.delivered, static_cast<std::uint64_t>(taken));
    EXPECT_EQ(c.failed, 0u);
    EXPECT_EQ(c.incomplete, 0u);
    camera.deactivate();
    EXPECT_EQ(camera.state(), CameraState::kConfigured);
  });
}

TEST(AravisCameraItest, TwoCamerasOnTheirOwnAddressesStreamTogether) {
  run_isolated([] {
    GvFakeCamera master_fake(kMasterAddress, "MASTER1");
    GvFakeCamera slave_fake(kSlaveAddress, "SLAVE1");
    AravisCameraOptions mo = small_options("MASTER1");
    mo.name = "master";
    AravisCameraOptions so = small_options("SLAVE1");
    so.name = "slave";
    so.pixel_format = PixelFormat::kBayerRG8;
    AravisCamera master(mo), slave(so);
    master.configure();
    slave.configure();
    EXPECT_EQ(slave.device_address(), kSlaveAddress);
    master.activate();
    slave.activate();
    Frame frame;
    for (int i = 0; i < 20; ++i) {
      CycleResult r = master.take_latest(&frame, kTakeTimeoutNs);
      ASSERT_TRUE(r.is_ok()) << r.error;
      EXPECT_EQ(frame.format, PixelFormat::kMono8);
      r = slave.take_latest(&frame, kTakeTimeoutNs);
      ASSERT_TRUE(r.is_ok()) << r.error;
      EXPECT_EQ(frame.format, PixelFormat::kBayerRG8);
    }
    EXPECT_GT(master.counters().completed, 0u);
    EXPECT_GT(slave.counters().completed, 0u);
  });
}

TEST(AravisCameraItest, BadDeviceIdIsAClearError) {
  run_isolated([] {
    GvFakeCamera fake(kMasterAddress, "REAL1");
    AravisCameraOptions o = small_options("REAL1");
    o.device_id = "No-Such-Camera";
    AravisCamera camera(o);
    try {
      camera.configure();
      ADD_FAILURE() << "configure() accepted a device id that does not exist";
    } catch (const std::runtime_error& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("No-Such-Camera"), std::string::npos) << what;
      EXPECT_NE(what.find("test-REAL1"), std::string::npos) << what;
      EXPECT_NE(what.find("REAL1"), std::string::npos) << "lists the devices found: " << what;
    }
    EXPECT_EQ(camera.state(), CameraState::kUnconfigured);
    EXPECT_THROW(camera.activate(), std::logic_error);
  });
}

TEST(AravisCameraItest, OpensByDeviceIdAndByAddress) {
  run_isolated([] {
    GvFakeCamera fake(kSlaveAddress, "BYID1");
    AravisCameraOptions by_id = small_options("BYID1");
    by_id.device_id = "Aravis-Fake-BYID1";
    {
      AravisCamera a(by_id);  // released before b opens: a device has one controller
      a.configure();
      EXPECT_EQ(a.device_id(), "Aravis-Fake-BYID1");
    }
    AravisCameraOptions by_address = small_options("BYID1");
    by_address.serial.clear();
    by_address.device_id = kSlaveAddress;
    AravisCamera b(by_address);
    b.configure();
    EXPECT_EQ(b.device_id(), "Aravis-Fake-BYID1");
    b.activate();
    Frame frame;
    const CycleResult r = b.take_latest(&frame, kTakeTimeoutNs);
    EXPECT_TRUE(r.is_ok()) << r.error;
  });
}

TEST(AravisCameraItest, DroppedPacketsAreCountedAndFramesMarked) {
  run_isolated([] {
    // The fake camera of Aravis 0.8.26 has no packet-loss setting: starve the stream socket
    // instead (a 1 MB frame in 1400-byte packets into a minimal receive buffer), which loses
    // packets in the kernel exactly as a too-small rmem_max does on the rig. The fake camera does
    // not answer resend requests, so those frames stay incomplete.
    GvFakeCamera fake(kMasterAddress, "LOSSY1");
    AravisCameraOptions o = small_options("LOSSY1");
    o.region_width = 1024;
    o.region_height = 1024;
    o.frame_rate_hz = 30.0;
    o.packet_size_bytes = 1400;
    o.packet_socket = false;    // the AF_PACKET ring would bypass the socket buffer
    o.socket_buffer_bytes = 1;  // the kernel rounds up to its minimum
    o.frame_retention_s = 0.05;
    o.packet_timeout_s = 0.01;
    AravisCamera camera(o);
    camera.configure();
    camera.activate();
    Frame frame;
    int marked = 0;
    const auto t0 = std::chrono::steady_clock::now();
    while (marked < 3 && seconds_since(t0) < 10.0) {
      if (!camera.take_latest(&frame, kTakeTimeoutNs).is_ok()) continue;
      if (frame.status == FrameStatus::kMissingPackets) ++marked;
    }
    const CameraCounters c = camera.counters();
    EXPECT_GE(marked, 3) << "frames with lost packets are delivered marked kMissingPackets";
    EXPECT_GT(c.missing_packets, 0u);
    EXPECT_GE(c.incomplete, static_cast<std::uint64_t>(marked));
    EXPECT_GT(c.failed + c.incomplete, 0u);
  });
}

TEST(AravisCameraItest, ResumesAfterTheCameraComesBack) {
  run_isolated([] {
    AravisCameraOptions o = small_options("GONE1");
    o.frame_rate_hz = 50.0;
    auto fake = std::make_unique<GvFakeCamera>(kSlaveAddress, "GONE1");
    AravisCamera camera(o);
    camera.configure();
    camera.activate();
    Frame frame;
    for (int i = 0; i < 10; ++i) ASSERT_TRUE(camera.take_latest(&frame, kTakeTimeoutNs).is_ok());
    const std::uint64_t id_before = frame.frame_id;

    fake.reset();  // the camera disappears (power cut, cable)
    const auto lost = std::chrono::steady_clock::now();
    while (camera.state() != CameraState::kReconnecting && seconds_since(lost) < 15.0) {
      std::this_thread::sleep_for(10ms);
    }
    ASSERT_EQ(camera.state(), CameraState::kReconnecting) << camera.last_error();
    EXPECT_FALSE(camera.take_latest(&frame, 100'000'000).is_ok()) << "no frames while it is gone";
    std::this_thread::sleep_for(1500ms);  // several failed reconnect attempts with backoff

    fake = std::make_unique<GvFakeCamera>(kSlaveAddress, "GONE1");
    const auto back = std::chrono::steady_clock::now();
    bool resumed = false;
    while (!resumed && seconds_since(back) < 10.0) {
      resumed = camera.take_latest(&frame, 100'000'000).is_ok();
    }
    const double resume_s = seconds_since(back);
    std::printf("[          ] frames resumed %.3f s after the camera came back\n", resume_s);
    ASSERT_TRUE(resumed) << camera.last_error();
    // The requirement: frames resume within 3 s without restarting the process.
    EXPECT_LT(resume_s, 3.0);
    EXPECT_GT(frame.frame_id, id_before) << "ids stay monotonic across the reconnection";
    EXPECT_EQ(camera.state(), CameraState::kStreaming);
    EXPECT_GE(camera.counters().reconnects, 1u);
  });
}

TEST(AravisCameraItest, ControlLostSignalAloneTriggersReconnection) {
  run_isolated([] {
    AravisCameraOptions o = small_options("CTRL1");
    o.stream_timeout_s = 0.0;  // only Aravis's control-lost signal can notice the loss
    auto fake = std::make_unique<GvFakeCamera>(kMasterAddress, "CTRL1");
    AravisCamera camera(o);
    camera.configure();
    camera.activate();
    Frame frame;
    ASSERT_TRUE(camera.take_latest(&frame, kTakeTimeoutNs).is_ok());
    fake.reset();
    const auto lost = std::chrono::steady_clock::now();
    while (camera.state() != CameraState::kReconnecting && seconds_since(lost) < 20.0) {
      std::this_thread::sleep_for(10ms);
    }
    ASSERT_EQ(camera.state(), CameraState::kReconnecting) << "control-lost was never acted on";
    bool warned = false;
    for (const auto& w : camera.warnings()) warned = warned || w.find("control-lost") != std::string::npos;
    EXPECT_TRUE(warned);
    fake = std::make_unique<GvFakeCamera>(kMasterAddress, "CTRL1");
    bool resumed = false;
    const auto back = std::chrono::steady_clock::now();
    while (!resumed && seconds_since(back) < 10.0) {
      resumed = camera.take_latest(&frame, 100'000'000).is_ok();
    }
    EXPECT_TRUE(resumed) << camera.last_error();
  });
}

TEST(AravisCameraItest, SoftwareAndHardwareTriggerSettingsReachTheCamera) {
  run_isolated([] {
    GvFakeCamera master_fake(kMasterAddress, "TRIGM");
    GvFakeCamera slave_fake(kSlaveAddress, "TRIGS");
    AravisCameraOptions mo = small_options("TRIGM");
    mo.trigger.mode = TriggerMode::kSoftware;
    AravisCameraOptions so = small_options("TRIGS");
    so.trigger.mode = TriggerMode::kHardware;
    so.trigger.source = "Line0";
    AravisCamera master(mo), slave(so);
    master.configure();
    slave.configure();
    master.activate();
    slave.activate();
    EXPECT_TRUE(arv_fake_camera_is_in_software_trigger_mode(master_fake.fake()));
    EXPECT_EQ(slave_fake.read_register(ARV_FAKE_CAMERA_REGISTER_TRIGGER_MODE), 1u);
    EXPECT_FALSE(arv_fake_camera_is_in_software_trigger_mode(slave_fake.fake()));
    const CycleResult r = master.software_trigger();
    EXPECT_TRUE(r.is_ok()) << r.error;
    EXPECT_TRUE(arv_fake_camera_check_and_acknowledge_software_trigger(master_fake.fake()))
        << "TriggerSoftware reached the camera";
    EXPECT_FALSE(slave.software_trigger().is_ok()) << "hardware-triggered camera refuses";
  });
}

TEST(AravisCameraItest, WarnsWithTheFixWhenRmemMaxIsTooSmall) {
  run_isolated([] {
    GvFakeCamera fake(kMasterAddress, "RMEM1");
    const std::string path = "/tmp/ptz_rmem_max_" + std::to_string(getpid());
    std::ofstream(path) << 4096 << "\n";
    AravisCameraOptions o = small_options("RMEM1");
    o.rmem_max_path = path;
    AravisCamera camera(o);
    camera.configure();
    bool warned = false;
    for (const auto& w : camera.warnings()) {
      warned = warned || (w.find("net.core.rmem_max") != std::string::npos &&
                          w.find("sysctl -w net.core.rmem_max=") != std::string::npos);
    }
    EXPECT_TRUE(warned);
    std::remove(path.c_str());
  });
}

}  // namespace
}  // namespace ptz::drivers::aravis
