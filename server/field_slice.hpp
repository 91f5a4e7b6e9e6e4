// A horizontal slice of the distance field as the protocol's EdfSlice: the edf_slice stream
// (binary frames) and the recordings' /edf_slice channel draw the same cells.
#pragma once

#include "perception/distance_field_snapshot.hpp"
#include "protocol/messages.hpp"

namespace craneassist::server {

// The grid layer that holds height z (clamped into the grid).
int sliceCell(const perception::GridSpec& grid, double z);
// Every cell of that layer: the distance quantised to one byte (0 = contact, 255 = the
// field's max distance or more) and, when the field tracks observed space, 1 where the
// cell is unobserved.
protocol::EdfSlice edfSliceOf(const perception::DistanceFieldSnapshot& field, double z);

}  // namespace craneassist::server
