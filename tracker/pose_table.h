// Reading one pose back from a pose table written by conetrack.
//
// Purpose: start a tracking run from a known pose (`conetrack track
// --start-pose FILE[:FRAME]`), for example a frame of an earlier run of the
// same take, instead of the automatic initialisation. Two table layouts are
// read, both written by conetrack:
//   poses.csv  (`conetrack track` reports): comma-separated, header "frame,<54 parameter names>,<joint>.x,..."
//   poses.tsv  (daemon sessions, daemon/pose_files.h): '#' comment lines, then a tab-separated header
//              "frame trigger ... <54 parameter names> ..."
// The separator is taken from the header line (tab if it has one, else comma). Columns are matched to the
// model's parameters by name (BodyModel::ParamNames(): root.rx root.ry root.rz root.x root.y root.z, then the
// DOF names), so the order of the columns and any extra columns do not matter; every parameter must be there.
// The root rotation columns are a rotation vector (rad), the translation metres, the joint angles radians
// (kinematics.h, Pose::FromVector).
//
// Thread-safety: a pure function. Errors: std::runtime_error naming the file (and the line for bad values).
#pragma once

#include <string>

#include "tracker/body_model.h"
#include "tracker/kinematics.h"

namespace conetrack::tracker {

// The pose of the row whose "frame" column equals `frame`; frame < 0: the first row.
// Throws std::runtime_error when the file cannot be read, a parameter column is missing, a value is not a finite
// number, or no row has that frame.
Pose ReadPoseFromTable(const std::string& path, int frame, const BodyModel& model);

// Splits "FILE[:FRAME]" (the --start-pose argument): *frame = -1 without ":FRAME". A ':' followed by anything but
// a non-negative integer belongs to the path. Returns the path.
std::string SplitPoseSpec(const std::string& spec, int* frame);

}  // namespace conetrack::tracker
