// The Livox SDK 2 protocol (the Mid-360), both sides, as the public SDK sources
// (Livox-SDK/Livox-SDK2, sdk_core/comm) and Livox's Mid-360 communication protocol document
// describe it. Standard library only; no exceptions on the receive path: a value, or the
// reason it is refused.
//
// Control frames (discovery, commands, ACKs, the device's pushes), UDP, little-endian:
//   sof 0xAA | version 0 | length u16 (whole frame) | seq u32 | cmd_id u16 | cmd_type
//   (0 command, 1 ACK) | sender (0 host, 1 LiDAR) | 6 reserved | crc16 over bytes 0..17 |
//   crc32 over the data (0 without data) | data
// CRC16 is CRC-16/CCITT-FALSE (check value 0x29B1), CRC32 the IEEE CRC-32 (0xCBF43926).
//
// Point packets (no control framing), on the point and IMU ports:
//   version 0 | length u16 | time_interval u16 (0.1 us, first to last point) | dot_num u16 |
//   udp_cnt u16 | frame_cnt u8 | data_type u8 | time_type u8 | 12 reserved |
//   crc32 over time stamp + data | time stamp u64 ns (first point) | dot_num records
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "server/lidar/livox_protocol.hpp"  // livox::Point, livox::Return

namespace craneassist::lidar::livox2 {

// The Mid-360's ports; a host's are one higher by convention (any will do).
inline constexpr std::uint16_t kDetectionPort = 56000;
inline constexpr std::uint16_t kCommandPort = 56100;
inline constexpr std::uint16_t kPushPort = 56200;
inline constexpr std::uint16_t kPointPort = 56300;
inline constexpr std::uint16_t kImuPort = 56400;
inline constexpr std::uint8_t kDeviceTypeMid360 = 9;

std::uint16_t crc16(std::span<const std::uint8_t> bytes);
std::uint32_t crc32(std::span<const std::uint8_t> bytes);

// ---- control frames ---------------------------------------------------------------------

inline constexpr std::size_t kControlHeaderBytes = 24;
inline constexpr std::size_t kControlMaxBytes = 1400;

enum class Command : std::uint16_t {
  kDetection = 0x0000,  // discovery by broadcast
  kConfigure = 0x0100,  // key-value write
  kQuery = 0x0101,      // key read
  kPush = 0x0102,       // the device's periodic state (device -> host)
  kReboot = 0x0200,
};
const char* toString(Command c);  // "configure"; "command 0x0301" for others
enum class CommandType : std::uint8_t { kCommand = 0, kAck = 1 };
enum class Sender : std::uint8_t { kHost = 0, kLidar = 1 };

struct ControlFrame {
  std::uint32_t seq = 0;
  std::uint16_t cmd_id = 0;
  CommandType type = CommandType::kCommand;
  Sender sender = Sender::kHost;
  std::vector<std::uint8_t> data;
  Command command() const { return static_cast<Command>(cmd_id); }
};
std::vector<std::uint8_t> encode(const ControlFrame& frame);

struct ControlParse {
  std::optional<ControlFrame> frame;
  std::string error;  // "truncated: 20 bytes", "crc16 ...", ...
};
ControlParse parseControl(std::span<const std::uint8_t> datagram);

// ---- payloads ---------------------------------------------------------------------------

// The ACK of a detection (24 bytes).
struct Detection {
  std::uint8_t ret_code = 0;
  std::uint8_t device_type = kDeviceTypeMid360;
  std::string serial;                 // up to 16 characters (NUL padded on the wire)
  std::array<std::uint8_t, 4> ip{};   // octets in dotted order
  std::uint16_t cmd_port = kCommandPort;
};
std::vector<std::uint8_t> encode(const Detection& d);
std::optional<Detection> decodeDetection(std::span<const std::uint8_t> data);

enum class Key : std::uint16_t {
  kPointDataType = 0x0000,      // 1 byte: 1 Cartesian high, 2 Cartesian low, 3 spherical
  kPatternMode = 0x0001,
  kPushHost = 0x0005,           // HostAddress: where the state pushes go
  kPointHost = 0x0006,          // ... the point packets
  kImuHost = 0x0007,            // ... the IMU packets
  kWorkMode = 0x001A,           // 1 byte: 1 sampling, 2 idle, 9 ready
  kImuEnable = 0x001C,
  kSerial = 0x8000,             // 16 bytes
  kWorkState = 0x8006,          // 1 byte, WorkState
  kCoreTemperature = 0x8007,    // int32, 0.01 degC
  kTimeSyncType = 0x800C,       // 1 byte: 0 none, 1 PTP, 2 GPS
  kDiagnostics = 0x800E,        // u16, four 4-bit fields (0 = normal)
  kFirmwareType = 0x8010,       // 1 byte: 0 loader, 1 application
};
enum class WorkState : std::uint8_t {
  kSampling = 0x01, kIdle = 0x02, kError = 0x04, kSelfCheck = 0x05, kMotorStartup = 0x06, kUpgrade = 0x08,
  kReady = 0x09,
};
const char* toString(WorkState s);  // "sampling"; "state 0x07" for others
enum class PointDataType : std::uint8_t { kImu = 0x00, kCartesianHigh = 0x01, kCartesianLow = 0x02, kSpherical = 0x03 };

struct KeyValue {
  std::uint16_t key = 0;
  std::vector<std::uint8_t> value;
};
KeyValue keyByte(Key key, std::uint8_t value);

// Where the device is to send a kind of data (8 bytes: ip, host port, device port).
struct HostAddress {
  std::array<std::uint8_t, 4> ip{};
  std::uint16_t host_port = 0, device_port = 0;
};
KeyValue keyHost(Key key, const HostAddress& a);
std::optional<HostAddress> decodeHostAddress(std::span<const std::uint8_t> value);

// A configure command's or a push's data: key_num u16, 2 reserved, {key u16, length u16,
// value} x key_num.
std::vector<std::uint8_t> encodeKeyValues(std::span<const KeyValue> list);
std::optional<std::vector<KeyValue>> decodeKeyValues(std::span<const std::uint8_t> data);

// The ACK of a configure command: ret_code, and the key refused (0 if none).
struct ConfigureAck {
  std::uint8_t ret_code = 0;
  std::uint16_t error_key = 0;
};
std::vector<std::uint8_t> encode(const ConfigureAck& a);
std::optional<ConfigureAck> decodeConfigureAck(std::span<const std::uint8_t> data);

// A query: key_num u16, 2 reserved, key u16 x key_num. Its ACK: ret_code, key_num u16, then
// the key-value list (from byte 3).
std::vector<std::uint8_t> encodeQuery(std::span<const Key> keys);
std::optional<std::vector<std::uint16_t>> decodeQuery(std::span<const std::uint8_t> data);
struct QueryAck {
  std::uint8_t ret_code = 0;
  std::vector<KeyValue> values;
};
std::vector<std::uint8_t> encode(const QueryAck& a);
std::optional<QueryAck> decodeQueryAck(std::span<const std::uint8_t> data);

// The value of `key` in a list, if present.
const KeyValue* find(std::span<const KeyValue> list, Key key);

// ---- point packets ----------------------------------------------------------------------

inline constexpr std::size_t kPacketHeaderBytes = 36;
inline constexpr std::size_t kPointsPerPacket = 96;
enum class TimeType : std::uint8_t { kNone = 0, kPtp = 1, kGps = 2 };
std::size_t recordBytes(PointDataType t);  // 24 (IMU), 14, 8, 10

struct PacketHeader {
  std::uint8_t version = 0;
  double time_interval_s = 0;   // first to last point, 0.1 us resolution
  std::uint16_t udp_count = 0;
  std::uint8_t frame_count = 0;
  PointDataType data_type = PointDataType::kSpherical;
  TimeType time_type = TimeType::kNone;
  std::uint64_t timestamp_ns = 0;  // the first point's
};

struct PointPacket {
  PacketHeader header;
  std::vector<livox::Point> points;  // one return each
  // kImu only: gyro rad/s and acceleration m/s^2 (the wire's g converted).
  std::array<float, 3> gyro{}, accel{};
};
// `points` are the records; for kImu, gyro and accel are written instead (one record).
std::vector<std::uint8_t> encode(const PacketHeader& h, std::span<const livox::Point> points,
                                 const std::array<float, 3>& gyro = {}, const std::array<float, 3>& accel = {});

struct PacketParse {
  std::optional<PointPacket> packet;
  std::string error;  // "truncated: 30 bytes", "version 1", "data type 7", "crc32 ...", ...
};
PacketParse parsePointPacket(std::span<const std::uint8_t> datagram);

}  // namespace craneassist::lidar::livox2
