// Where the shipped files (configs, scenarios, web) are found: the repository when run
// from a checkout, the installed share folder otherwise.
#pragma once

#include <string>

namespace craneassist::server {

// The first of: $CRANEASSIST_DATA_DIR, the working directory's deploy/, the folder of the
// executable's ../share/craneassist/ (installed), and the source tree's deploy/ (build).
// Returns "<data>/<relative>" of the first that holds it, or `relative` unchanged.
std::string findDataFile(const std::string& relative);

}  // namespace craneassist::server
