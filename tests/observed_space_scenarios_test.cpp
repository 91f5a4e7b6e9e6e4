// The observed-space scenarios (issue 14, deploy/scenarios/observed_*.json), each run
// through the whole pipeline and checked against the row that deploy/scenarios/README.md
// states for it: the test reads the README's "Observed space" table, so a row that the
// code no longer meets fails here, and a scenario file without a row fails too.
//
// Every row: the outcome and the stop code as written, no contact on the true geometry,
// the closest approach within 0.12 m (15 % where farther than 0.8 m) of the figure written, and no link ever inside space
// that was not known free in the map the crane was steered by.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <ostream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include <nlohmann/json.hpp>

#include "control/sim/scenario_file.hpp"
#include "control/sim/scenario_runner.hpp"

namespace craneassist::sim {
namespace {

const std::string kDir = std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/scenarios/";

struct Row {
  std::string file;      // without .json
  std::string outcome;   // reached | stopped | timeout
  std::vector<std::string> codes;  // the stop codes the row allows, "-" for none
  double closest = 0;    // m, the least clearance to the true geometry
};

// The rows of the README's table under "## Observed space": | `file` | what | outcome |
// stop code | closest (m) |. Cells in backticks; the stop code cell may name several codes
// ("`a` or `b`": which one binds depends on the run), or "-" for none; the closest as a
// plain number.
std::vector<Row> readmeRows() {
  std::ifstream in(kDir + "README.md");
  std::string line;
  bool inside = false;
  std::vector<Row> rows;
  const std::regex row(R"(^\|\s*`([a-z0-9_]+)`\s*\|[^|]*\|\s*`([a-z_]+)`\s*\|([^|]*)\|\s*([0-9.]+)\s*\|)");
  const std::regex code("`([a-z_]+)`");
  while (std::getline(in, line)) {
    if (line.rfind("## ", 0) == 0) inside = line.rfind("## Observed space", 0) == 0;
    std::smatch m;
    if (!inside || !std::regex_search(line, m, row)) continue;
    Row r{m[1], m[2], {}, std::stod(m[4])};
    const std::string cell = m[3];
    for (auto it = std::sregex_iterator(cell.begin(), cell.end(), code); it != std::sregex_iterator(); ++it)
      r.codes.push_back((*it)[1]);
    if (r.codes.empty()) r.codes.push_back("-");
    rows.push_back(r);
  }
  return rows;
}

std::string nameOf(const testing::TestParamInfo<Row>& info) { return info.param.file; }
void PrintTo(const Row& r, std::ostream* os) {
  *os << r.file << ": " << r.outcome;
  for (const std::string& c : r.codes) *os << " " << c;
  *os << " " << r.closest << " m";
}

class ObservedSpaceScenario : public testing::TestWithParam<Row> {};

TEST_P(ObservedSpaceScenario, EndsAsItsReadmeRowSaysWithoutContactAndNeverInUnobservedSpace) {
  const Row& row = GetParam();
  const std::string file = kDir + row.file + ".json";
  RunOptions options;
  options.scenario_file = file;
  const ScenarioResult r = runScenario(loadScenarioFile(file), options);
  const std::string json = toJson(r).dump();
  EXPECT_EQ(r.outcome, row.outcome) << json;
  const std::string code = r.stop_reason ? r.stop_reason->code : std::string("-");
  EXPECT_NE(std::find(row.codes.begin(), row.codes.end(), code), row.codes.end()) << code << ": " << json;
  const double closest = std::min({r.min_clearance[0], r.min_clearance[1], r.min_clearance[2]});
  EXPECT_GT(closest, 0.0) << "contact: " << json;
  EXPECT_NEAR(closest, row.closest, std::max(0.12, 0.15 * row.closest)) << json;
  ASSERT_TRUE(r.min_unobserved_clearance) << "the map did not track observed space";
  EXPECT_GT(*r.min_unobserved_clearance, -0.05) << "a link went into space not known free: " << json;
  RecordProperty("closest_m", std::to_string(closest));
  std::printf("%s: %s %s, closest %.3f m, to unobserved space %.3f m\n", row.file.c_str(), r.outcome.c_str(),
              r.stop_reason ? r.stop_reason->code.c_str() : "-", closest, *r.min_unobserved_clearance);
}

INSTANTIATE_TEST_SUITE_P(Readme, ObservedSpaceScenario, testing::ValuesIn(readmeRows()), nameOf);

// The shipped configuration's copy of deploy/config with the observed-space settings that
// close the creep (perception.json sweep_grant "inset", relief 0.05; mpc.json's unobserved
// barrier on): what perception/README.md ("Unknown space") measures for it.
std::string strictConfigDir() {
  const std::filesystem::path src = std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config";
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("craneassist_strict_observed_config_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  for (const auto& e : std::filesystem::directory_iterator(src)) std::filesystem::copy(e.path(), dir / e.path().filename());
  const auto edit = [&](const std::string& file, const auto& change) {
    std::ifstream in(dir / file);
    nlohmann::json j = nlohmann::json::parse(in);
    change(j);
    std::ofstream(dir / file) << j.dump(2);
  };
  edit("perception.json", [](nlohmann::json& j) {
    j["unknown"]["sweep_grant"] = "inset";
    j["unknown"]["margin_relief"] = 0.05;
  });
  edit("mpc.json", [](nlohmann::json& j) {
    j["collision"]["unobserved"] = {{"enabled", true}, {"margin", 0.05}, {"slope_at_contact", 100.0}};
  });
  return dir.string();
}

// Issue 14's creep, measured: with the shipped padded sweep the crane vouches for cells no
// sensor has seen (the band ahead of a sphere pressing on unobserved space); with the inset
// sweep and the MPC's unobserved barrier it vouches for none, and touches nothing.
TEST(ObservedSpaceCreep, ThePaddedSweepVouchesForUnseenSpaceTheInsetSweepWithTheBarrierForNone) {
  const std::string file = kDir + "observed_trunk_at_crown_height.json";
  RunOptions options;
  options.scenario_file = file;
  const ScenarioResult shipped = runScenario(loadScenarioFile(file), options);
  ASSERT_TRUE(shipped.unvouched_swept_cells);
  EXPECT_GT(*shipped.unvouched_swept_cells, 0u) << "the shipped padded sweep no longer creeps: update the READMEs";
  options.config_dir = strictConfigDir();
  const ScenarioResult strict = runScenario(loadScenarioFile(file), options);
  const std::string json = toJson(strict).dump();
  ASSERT_TRUE(strict.unvouched_swept_cells);
  EXPECT_EQ(*strict.unvouched_swept_cells, 0u) << json;
  EXPECT_FALSE(strict.collided) << json;
  ASSERT_TRUE(strict.min_unobserved_clearance);
  EXPECT_GT(*strict.min_unobserved_clearance, -0.05) << json;
  // Not asserted: how the run ends. It stands at its start while the navigator looks again
  // (perception/README.md: one of the reasons the mode is not shipped).
  std::printf("padded sweep: %zu cells vouched for by the crane alone; inset sweep with the barrier: %zu\n",
              *shipped.unvouched_swept_cells, *strict.unvouched_swept_cells);
}

TEST(ObservedSpaceScenarios, EveryShippedFileHasARowAndEveryKindIsThereInAutoAndAJoystickMode) {
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::directory_iterator(kDir)) {
    const std::string n = e.path().filename().string();
    if (n.rfind("observed_", 0) == 0 && e.path().extension() == ".json") files.push_back(e.path().stem().string());
  }
  const std::vector<Row> rows = readmeRows();
  for (const std::string& f : files) {
    EXPECT_TRUE(std::any_of(rows.begin(), rows.end(), [&](const Row& r) { return r.file == f; })) << f << " has no README row";
  }
  for (const char* kind : {"trunk_at_crown_height", "trunk_behind_trunk", "thick_wall_far_side", "overhead_beam",
                           "wall_along_radius"}) {
    const std::string base = std::string("observed_") + kind;
    int autos = 0, joysticks = 0;
    for (const std::string& f : files) {
      if (f == base) ++autos;
      else if (f.rfind(base + "_", 0) == 0) ++joysticks;
    }
    EXPECT_EQ(autos, 1) << kind;
    EXPECT_GE(joysticks, 1) << kind;
  }
}

}  // namespace
}  // namespace craneassist::sim
