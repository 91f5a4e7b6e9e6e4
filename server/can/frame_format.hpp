// What `craneassist can-dump` prints for one received frame, decoded with the frame map:
// a line of text for a person, or one JSON object for a script.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "server/can/can_socket.hpp"
#include "server/can/frame_map.hpp"

namespace craneassist::can {

// "<stamp> <id> [<dlc>] <data bytes>  <meaning>", e.g.
//   0.020000 0CFDD633 [8] 10 96 44 3F FF 70 FF FF  joystick 0 (SA 0x33) BJM1: x +0.600 (slew +0.600), ...
// The meaning: a joystick message with each axis and the functions bound to it and every
// button state (the enable and mode buttons named); a sensor frame with each field's value
// in SI units; an error frame's bus error in words; "not in the map"; "INVALID: <why>"; a
// read failure's text. No line break at the end.
std::string formatFrameText(const FrameMap& map, const Received& received, double stamp_s);

// The same as one JSON object: {"t", "id" ("0x..."), "extended", "dlc", "data" (hex),
// "kind" ("joystick" | "sensor" | "error" | "unknown" | "remote_request" | "failure"), ...}.
nlohmann::json formatFrameJson(const FrameMap& map, const Received& received, double stamp_s);

}  // namespace craneassist::can
