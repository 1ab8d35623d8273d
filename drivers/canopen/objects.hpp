// CANopen (CiA 301) and CiA 402 drive-profile constants: COB-IDs, NMT commands, SDO command
// specifiers, object dictionary indices, statusword/controlword bits, abort and EMCY codes.
// Every CANopen number used by the driver and the simulated drive lives here (none inline).
#pragma once

#include <cstdint>

namespace ptz::drivers::canopen {

// ---- Identifiers (11-bit, predefined connection set, CiA 301 7.3.5) ----
inline constexpr std::uint8_t kMinNodeId = 1;
inline constexpr std::uint8_t kMaxNodeId = 127;

namespace cob {
inline constexpr std::uint32_t kNmt = 0x000;
inline constexpr std::uint32_t kSync = 0x080;
inline constexpr std::uint32_t kEmcyBase = 0x080;    // + node id
inline constexpr std::uint32_t kTpdo1Base = 0x180;   // drive -> master
inline constexpr std::uint32_t kRpdo1Base = 0x200;   // master -> drive
inline constexpr std::uint32_t kTpdo2Base = 0x280;
inline constexpr std::uint32_t kRpdo2Base = 0x300;
inline constexpr std::uint32_t kTsdoBase = 0x580;    // SDO server -> client (replies)
inline constexpr std::uint32_t kRsdoBase = 0x600;    // SDO client -> server (requests)
inline constexpr std::uint32_t kHeartbeatBase = 0x700;
inline constexpr std::uint32_t kFunctionMask = 0x780;  // function code bits of an 11-bit id
inline constexpr std::uint32_t kNodeMask = 0x07F;
// PDO COB-ID entry (0x14xx/0x18xx sub 1) bit 31: PDO does not exist / is disabled.
inline constexpr std::uint32_t kPdoInvalid = 0x80000000u;
}  // namespace cob

// ---- NMT (CiA 301 7.2.8.3) ----
enum class NmtCommand : std::uint8_t {
  kStart = 0x01,               // -> operational
  kStop = 0x02,                // -> stopped
  kEnterPreOperational = 0x80,
  kResetNode = 0x81,
  kResetCommunication = 0x82,
};
inline constexpr std::uint8_t kNmtAllNodes = 0;

// NMT state as carried by the heartbeat (CiA 301 7.2.8.3.2.1).
enum class NmtState : std::uint8_t {
  kBootUp = 0x00,
  kStopped = 0x04,
  kOperational = 0x05,
  kPreOperational = 0x7F,
};
const char* to_string(NmtState state);
inline constexpr std::uint8_t kHeartbeatStateMask = 0x7F;  // bit 7: toggle (node guarding only)

// ---- SDO (CiA 301 7.2.4.3) ----
namespace sdo {
// Command specifier in bits 5..7 of byte 0.
inline constexpr std::uint8_t kCsShift = 5;
inline constexpr std::uint8_t kCsMask = 0xE0;
// Client command specifiers (requests).
inline constexpr std::uint8_t kCcsDownloadSegment = 0;
inline constexpr std::uint8_t kCcsInitiateDownload = 1;
inline constexpr std::uint8_t kCcsInitiateUpload = 2;
inline constexpr std::uint8_t kCcsUploadSegment = 3;
inline constexpr std::uint8_t kCsAbort = 4;  // both directions
// Server command specifiers (replies).
inline constexpr std::uint8_t kScsUploadSegment = 0;
inline constexpr std::uint8_t kScsDownloadSegment = 1;
inline constexpr std::uint8_t kScsInitiateUpload = 2;
inline constexpr std::uint8_t kScsInitiateDownload = 3;
// Initiate flags.
inline constexpr std::uint8_t kSizeIndicated = 0x01;  // s
inline constexpr std::uint8_t kExpedited = 0x02;      // e
inline constexpr std::uint8_t kExpeditedUnusedShift = 2;  // n: bytes of data[4..7] not used
inline constexpr std::uint8_t kExpeditedUnusedMask = 0x0C;
// Segment flags.
inline constexpr std::uint8_t kToggle = 0x10;            // t
inline constexpr std::uint8_t kLastSegment = 0x01;       // c
inline constexpr std::uint8_t kSegmentUnusedShift = 1;   // n: bytes of data[1..7] not used
inline constexpr std::uint8_t kSegmentUnusedMask = 0x0E;
inline constexpr std::uint8_t kExpeditedMaxBytes = 4;
inline constexpr std::uint8_t kSegmentMaxBytes = 7;
// The largest object either side accepts (visible strings, domains); larger ones are refused.
inline constexpr std::uint32_t kMaxTransferBytes = 1024;

constexpr std::uint8_t command(std::uint8_t cs) { return static_cast<std::uint8_t>(cs << kCsShift); }
constexpr std::uint8_t specifier(std::uint8_t byte0) {
  return static_cast<std::uint8_t>((byte0 & kCsMask) >> kCsShift);
}
}  // namespace sdo

// SDO abort codes (CiA 301 table 22).
enum class SdoAbort : std::uint32_t {
  kNone = 0,
  kToggleBit = 0x05030000,
  kTimeout = 0x05040000,
  kBadCommand = 0x05040001,
  kInvalidBlockSize = 0x05040002,
  kOutOfMemory = 0x05040005,
  kUnsupportedAccess = 0x06010000,
  kWriteOnly = 0x06010001,
  kReadOnly = 0x06010002,
  kNoObject = 0x06020000,
  kNotMappable = 0x06040041,
  kPdoLength = 0x06040042,
  kParameterIncompatible = 0x06040043,
  kInternalIncompatible = 0x06040047,
  kHardware = 0x06060000,
  kLengthMismatch = 0x06070010,
  kLengthTooHigh = 0x06070012,
  kLengthTooLow = 0x06070013,
  kNoSubIndex = 0x06090011,
  kValueRange = 0x06090030,
  kValueTooHigh = 0x06090031,
  kValueTooLow = 0x06090032,
  kMaxBelowMin = 0x06090036,
  kGeneral = 0x08000000,
  kDataTransfer = 0x08000020,
  kLocalControl = 0x08000021,
  kDeviceState = 0x08000022,
  kNoData = 0x08000024,
};
// Human-readable text for an abort code ("unknown SDO abort code" when not in the table).
const char* sdo_abort_text(std::uint32_t code);

// ---- Object dictionary (CiA 301 and CiA 402-2) ----
struct ObjectAddress {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  friend constexpr bool operator==(ObjectAddress, ObjectAddress) = default;
};

namespace od {
// Communication profile.
inline constexpr ObjectAddress kDeviceType{0x1000, 0};
inline constexpr ObjectAddress kErrorRegister{0x1001, 0};
inline constexpr ObjectAddress kSyncCobId{0x1005, 0};
inline constexpr ObjectAddress kCommunicationCyclePeriod{0x1006, 0};  // us
inline constexpr ObjectAddress kDeviceName{0x1008, 0};                // visible string
inline constexpr std::uint16_t kConsumerHeartbeat = 0x1016;  // sub n: node << 16 | time_ms
inline constexpr ObjectAddress kProducerHeartbeat{0x1017, 0};  // ms
inline constexpr ObjectAddress kIdentityVendor{0x1018, 1};
inline constexpr ObjectAddress kIdentityProduct{0x1018, 2};
inline constexpr std::uint16_t kRpdoCommunicationBase = 0x1400;  // + PDO number - 1
inline constexpr std::uint16_t kRpdoMappingBase = 0x1600;
inline constexpr std::uint16_t kTpdoCommunicationBase = 0x1800;
inline constexpr std::uint16_t kTpdoMappingBase = 0x1A00;
inline constexpr std::uint8_t kPdoCobIdSub = 1;
inline constexpr std::uint8_t kPdoTransmissionTypeSub = 2;
inline constexpr std::uint8_t kPdoMaxMappedObjects = 8;
// Consumer heartbeat entry layout.
inline constexpr std::uint32_t kHeartbeatNodeShift = 16;
inline constexpr std::uint32_t kHeartbeatTimeMask = 0xFFFF;
// Manufacturer area: a scratch domain (used to exercise segmented transfers).
inline constexpr ObjectAddress kScratchDomain{0x2000, 0};

// CiA 402 drive profile (positions in encoder counts, velocities counts/s, accelerations counts/s^2).
inline constexpr ObjectAddress kErrorCode{0x603F, 0};
inline constexpr ObjectAddress kControlword{0x6040, 0};
inline constexpr ObjectAddress kStatusword{0x6041, 0};
inline constexpr ObjectAddress kQuickStopOptionCode{0x605A, 0};
inline constexpr ObjectAddress kModesOfOperation{0x6060, 0};
inline constexpr ObjectAddress kModesOfOperationDisplay{0x6061, 0};
inline constexpr ObjectAddress kPositionDemand{0x6062, 0};
inline constexpr ObjectAddress kPositionActual{0x6064, 0};
inline constexpr ObjectAddress kFollowingErrorWindow{0x6065, 0};
inline constexpr ObjectAddress kFollowingErrorTimeout{0x6066, 0};  // ms
inline constexpr ObjectAddress kPositionWindow{0x6067, 0};
inline constexpr ObjectAddress kVelocityActual{0x606C, 0};
inline constexpr ObjectAddress kTargetPosition{0x607A, 0};
inline constexpr ObjectAddress kHomeOffset{0x607C, 0};
inline constexpr ObjectAddress kSoftwareLimitMin{0x607D, 1};
inline constexpr ObjectAddress kSoftwareLimitMax{0x607D, 2};
inline constexpr ObjectAddress kMaxProfileVelocity{0x607F, 0};
inline constexpr ObjectAddress kProfileVelocity{0x6081, 0};
inline constexpr ObjectAddress kProfileAcceleration{0x6083, 0};
inline constexpr ObjectAddress kProfileDeceleration{0x6084, 0};
inline constexpr ObjectAddress kQuickStopDeceleration{0x6085, 0};
inline constexpr ObjectAddress kHomingMethod{0x6098, 0};
inline constexpr ObjectAddress kHomingSpeedSwitch{0x6099, 1};
inline constexpr ObjectAddress kHomingSpeedZero{0x6099, 2};
inline constexpr ObjectAddress kHomingAcceleration{0x609A, 0};
inline constexpr ObjectAddress kInterpolationPeriodValue{0x60C2, 1};
inline constexpr ObjectAddress kInterpolationPeriodIndex{0x60C2, 2};  // 10^index s
inline constexpr ObjectAddress kFollowingErrorActual{0x60F4, 0};
inline constexpr ObjectAddress kSupportedDriveModes{0x6502, 0};

// A PDO mapping entry: index << 16 | sub << 8 | length in bits.
constexpr std::uint32_t mapping_entry(ObjectAddress a, std::uint8_t bits) {
  return (static_cast<std::uint32_t>(a.index) << 16) | (static_cast<std::uint32_t>(a.sub) << 8) |
         bits;
}
constexpr ObjectAddress mapping_object(std::uint32_t entry) {
  return {static_cast<std::uint16_t>(entry >> 16), static_cast<std::uint8_t>((entry >> 8) & 0xFF)};
}
constexpr std::uint8_t mapping_bits(std::uint32_t entry) {
  return static_cast<std::uint8_t>(entry & 0xFF);
}
}  // namespace od

// PDO transmission types (CiA 301 7.5.2.35).
inline constexpr std::uint8_t kPdoSynchronousEverySync = 1;
inline constexpr std::uint8_t kPdoEventDriven = 0xFF;

// ---- CiA 402 modes of operation (0x6060) ----
enum class OperationMode : std::int8_t {
  kNone = 0,
  kProfilePosition = 1,
  kProfileVelocity = 3,
  kHoming = 6,
  kCyclicSynchronousPosition = 8,
};

// Homing methods (0x6098) the simulated drive implements.
inline constexpr std::int8_t kHomingOnHomeSwitchPositive = 19;  // move to the home switch
inline constexpr std::int8_t kHomingOnCurrentPosition = 37;     // no motion

// Quick stop option code 6: ramp down on the quick-stop deceleration and stay in Quick stop active.
inline constexpr std::int16_t kQuickStopRampAndStay = 6;

// ---- Statusword 0x6041 (CiA 402-2 8.4.2) ----
namespace sw {
inline constexpr std::uint16_t kReadyToSwitchOn = 1u << 0;
inline constexpr std::uint16_t kSwitchedOn = 1u << 1;
inline constexpr std::uint16_t kOperationEnabled = 1u << 2;
inline constexpr std::uint16_t kFault = 1u << 3;
inline constexpr std::uint16_t kVoltageEnabled = 1u << 4;
inline constexpr std::uint16_t kQuickStop = 1u << 5;  // 0: quick stop active
inline constexpr std::uint16_t kSwitchOnDisabled = 1u << 6;
inline constexpr std::uint16_t kWarning = 1u << 7;
inline constexpr std::uint16_t kRemote = 1u << 9;
inline constexpr std::uint16_t kTargetReached = 1u << 10;
inline constexpr std::uint16_t kInternalLimit = 1u << 11;
inline constexpr std::uint16_t kSetpointAcknowledge = 1u << 12;  // profile position
inline constexpr std::uint16_t kTargetFollowed = 1u << 12;       // cyclic synchronous position
inline constexpr std::uint16_t kHomingAttained = 1u << 12;       // homing
inline constexpr std::uint16_t kFollowingError = 1u << 13;       // profile / cyclic position
inline constexpr std::uint16_t kHomingError = 1u << 13;          // homing
// State decoding masks and values (table 30).
inline constexpr std::uint16_t kMaskShort = 0x004F;
inline constexpr std::uint16_t kMaskLong = 0x006F;
inline constexpr std::uint16_t kNotReadyToSwitchOnValue = 0x0000;  // short mask
inline constexpr std::uint16_t kSwitchOnDisabledValue = 0x0040;    // short mask
inline constexpr std::uint16_t kReadyToSwitchOnValue = 0x0021;     // long mask
inline constexpr std::uint16_t kSwitchedOnValue = 0x0023;          // long mask
inline constexpr std::uint16_t kOperationEnabledValue = 0x0027;    // long mask
inline constexpr std::uint16_t kQuickStopActiveValue = 0x0007;     // long mask
inline constexpr std::uint16_t kFaultReactionActiveValue = 0x000F; // short mask
inline constexpr std::uint16_t kFaultValue = 0x0008;               // short mask
}  // namespace sw

// ---- Controlword 0x6040 (CiA 402-2 8.4.1) ----
namespace cw {
inline constexpr std::uint16_t kSwitchOn = 1u << 0;
inline constexpr std::uint16_t kEnableVoltage = 1u << 1;
inline constexpr std::uint16_t kQuickStop = 1u << 2;  // 0: quick stop
inline constexpr std::uint16_t kEnableOperation = 1u << 3;
inline constexpr std::uint16_t kNewSetpoint = 1u << 4;        // profile position
inline constexpr std::uint16_t kHomingStart = 1u << 4;        // homing
inline constexpr std::uint16_t kChangeSetImmediately = 1u << 5;  // profile position
inline constexpr std::uint16_t kRelative = 1u << 6;           // profile position
inline constexpr std::uint16_t kFaultReset = 1u << 7;
inline constexpr std::uint16_t kHalt = 1u << 8;
// Device control commands (table 28) and the bits that decode them.
inline constexpr std::uint16_t kShutdown = kEnableVoltage | kQuickStop;               // 0x06
inline constexpr std::uint16_t kSwitchOnCommand = kShutdown | kSwitchOn;              // 0x07
inline constexpr std::uint16_t kDisableOperation = kSwitchOnCommand;                  // 0x07
inline constexpr std::uint16_t kEnableOperationCommand = kSwitchOnCommand | kEnableOperation;  // 0x0F
inline constexpr std::uint16_t kDisableVoltage = 0x0000;
inline constexpr std::uint16_t kQuickStopCommand = kEnableVoltage;                    // 0x02
inline constexpr std::uint16_t kCommandMask = 0x008F;  // bits 0..3 and 7
// Bits that decode Shutdown (x0xx x110) and Switch on / Enable operation (0xxx x111 / 0xxx 1111).
inline constexpr std::uint16_t kShutdownMask = 0x0087;
inline constexpr std::uint16_t kSwitchOnMask = 0x008F;
inline constexpr std::uint16_t kModeBitsMask = 0x0370; // bits 4..6, 8, 9: mode specific / halt
}  // namespace cw

// ---- EMCY (CiA 301 7.2.7, CiA 402 error codes) ----
namespace emcy {
inline constexpr std::uint8_t kFrameBytes = 8;  // code(2) + error register(1) + manufacturer(5)
inline constexpr std::uint16_t kNoError = 0x0000;
inline constexpr std::uint16_t kGeneric = 0x1000;
inline constexpr std::uint16_t kOverCurrent = 0x2310;
inline constexpr std::uint16_t kOverVoltage = 0x3210;
inline constexpr std::uint16_t kUnderVoltage = 0x3220;
inline constexpr std::uint16_t kDriveTemperature = 0x4310;
inline constexpr std::uint16_t kSoftwareParameter = 0x6320;
inline constexpr std::uint16_t kPositionSensor = 0x7305;
inline constexpr std::uint16_t kCanOverrun = 0x8110;
inline constexpr std::uint16_t kCanErrorPassive = 0x8120;
inline constexpr std::uint16_t kHeartbeat = 0x8130;  // life guard / heartbeat consumer timeout
inline constexpr std::uint16_t kBusOffRecovered = 0x8140;
// CAN communication errors (0x8110-0x81FF): the master was missed, the drive itself is sound.
inline constexpr bool is_can_communication(std::uint16_t code) { return (code & 0xFF00) == 0x8100; }
inline constexpr std::uint16_t kPdoLength = 0x8210;
inline constexpr std::uint16_t kFollowingError = 0x8611;
inline constexpr std::uint16_t kReferenceLimit = 0x8612;
inline constexpr std::uint16_t kSoftwareLimit = 0xFF01;  // manufacturer specific (simulated drive)
}  // namespace emcy
// Text of an EMCY error code; codes not in the table are decoded by their class (high byte).
const char* emcy_text(std::uint16_t code);

// Error register 0x1001 bits.
namespace error_register {
inline constexpr std::uint8_t kGeneric = 1u << 0;
inline constexpr std::uint8_t kCurrent = 1u << 1;
inline constexpr std::uint8_t kVoltage = 1u << 2;
inline constexpr std::uint8_t kTemperature = 1u << 3;
inline constexpr std::uint8_t kCommunication = 1u << 4;
inline constexpr std::uint8_t kProfile = 1u << 5;
inline constexpr std::uint8_t kManufacturer = 1u << 7;
}  // namespace error_register

}  // namespace ptz::drivers::canopen
