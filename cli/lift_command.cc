// geolift lift [--rules FILE] [--layer NAME] [--label NAME] | lift set | lift overrides:
// procedural lifting of the map into 3D meshes, with manual corrections.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <set>
#include <sstream>

#include "cli/context.h"
#include "cli/reports.h"
#include "core/error.h"
#include "core/input_file.h"
#include "lift/lift_db.h"
#include "lift/rules.h"

namespace geolift::cli {

nlohmann::json LiftRunJson(const lift::LiftRun& run) {
  // The stored report, with the run's own numbers; the wall count is `wall_triangles` here.
  nlohmann::json j = lift::LiftReportJson(run.report);
  j.erase("walls");
  j["wall_triangles"] = run.report.walls;
  j["stored"] = run.stored;
  j["replaced"] = run.replaced;
  j["points"] = run.points;
  j["point_sources"] = run.point_sources;
  j["seconds"] = {{"load", run.load_s}, {"lift", run.lift_s}, {"store", run.store_s}};
  return j;
}

void PrintLiftRun(const lift::LiftRun& run, std::ostream& out) {
  const lift::LiftReport& r = run.report;
  out << fmt::format("lifted {} of {} features into {} meshes ({} triangles) from {} points",
                     r.features - r.not_matched - r.skipped, r.features, run.stored, r.triangles,
                     run.points);
  if (!run.point_sources.empty()) out << fmt::format(" ({})", fmt::join(run.point_sources, ", "));
  out << "\n  features per rule:";
  for (const auto& [rule, n] : r.features_per_rule) out << fmt::format(" {} {}", rule, n);
  out << "\n  height sources:";
  for (const auto& [source, n] : r.height_sources) out << fmt::format(" [{}] {}", source, n);
  out << fmt::format(
      "\n  validity: {} of {} building solids closed, {} open; {} crack edges in the ground; {} "
      "wall triangles close height jumps\n",
      r.closed_solids, r.buildings, r.open_solids, r.crack_edges, r.walls);
  if (r.overlaps.features_cut > 0) {
    out << fmt::format(
        "  overlaps: {} feature(s) cut by higher ones ({} covered whole); area lost:",
        r.overlaps.features_cut, r.overlaps.features_covered);
    for (const auto& [rule, m2] : r.overlaps.area_lost_m2)
      out << fmt::format(" {} {:.1f} m2", rule, m2);
    bool gained = false;
    for (const auto& [rule, m2] : r.overlaps.area_gained_m2) gained |= m2 >= 0.05;
    if (gained) {
      out << "; gained closing gaps:";
      for (const auto& [rule, m2] : r.overlaps.area_gained_m2)
        if (m2 >= 0.05) out << fmt::format(" {} {:.1f} m2", rule, m2);
    }
    out << "\n";
  }
  if (r.stairs > 0)
    out << fmt::format("  stairs: {} lifted with {} steps in all\n", r.stairs, r.stair_steps);
  if (r.not_matched > 0)
    out << fmt::format("  {} feature(s) matched no rule and were not lifted\n", r.not_matched);
  for (size_t i = 0; i < r.problems.size() && i < 10; ++i)
    out << "  note: " << r.problems[i] << "\n";
  if (r.problems.size() > 10)
    out << fmt::format("  ... and {} more notes (--json lists them all)\n", r.problems.size() - 10);
  out << fmt::format("  {:.3f} s: load {:.3f}, lift {:.3f}, store {:.3f}\n",
                     run.load_s + run.lift_s + run.store_s, run.load_s, run.lift_s, run.store_s);
}

lift::LiftRequest LiftRequestFor(const std::string& rules_path) {
  lift::LiftRequest request;
  if (rules_path.empty()) {
    request.rules = lift::DefaultRules();
    request.rules_yaml = lift::DefaultRulesYaml();
  } else {
    request.rules_yaml = ReadTextFile(rules_path);
    request.rules = lift::ParseRules(request.rules_yaml, rules_path);
  }
  return request;
}

namespace {

struct LiftCommandOptions {
  std::string rules;
  std::vector<std::string> layers, labels;
  bool print_default_rules = false;
  bool json = false;
};

// The names in `column` of `table` (fixed identifiers, never user text).
std::set<std::string> NamesIn(sql::Connection& conn, const char* table, const char* column) {
  const sql::Result r = conn.Exec(fmt::format("SELECT DISTINCT {} FROM {}", column, table));
  std::set<std::string> names;
  for (int i = 0; i < r.Rows(); ++i) names.emplace(r.Text(i, 0));
  return names;
}

// Fails naming the first of `wanted` that is not in `known` (and the known ones), so a typo in
// --layer, --label or a rule's point_sources does not lift nothing and report success.
void RequireKnown(const std::vector<std::string>& wanted, const std::set<std::string>& known,
                  const std::string& what) {
  for (const std::string& name : wanted) {
    if (known.count(name)) continue;
    std::string names;
    for (const std::string& k : known) names += (names.empty() ? "" : ", ") + k;
    Fail("{} '{}' is not in the project ({})", what, name,
         names.empty() ? "there are none" : names);
  }
}

void CheckLiftNames(sql::Connection& conn, const lift::LiftRequest& request) {
  RequireKnown(request.layers, NamesIn(conn, "layers", "name"), "--layer: the layer");
  RequireKnown(request.labels, NamesIn(conn, "labels", "name"), "--label: the label");
  RequireKnown(request.rules.point_sources, NamesIn(conn, "reconstructions", "name"),
               request.rules.source + ": point_sources: the reconstruction");
}

int RunLift(const Context& ctx, const LiftCommandOptions& o) {
  if (o.print_default_rules) {
    std::cout << lift::DefaultRulesYaml();
    return 0;
  }
  lift::LiftRequest request = LiftRequestFor(o.rules);
  request.layers = o.layers;
  request.labels = o.labels;
  sql::Connection conn = ctx.Connect();
  sql::Transaction tx(conn);
  CheckLiftNames(conn, request);
  const lift::LiftRun run = lift::LiftProject(conn, request);
  tx.Commit();
  if (o.json) {
    PrintJson(LiftRunJson(run));
  } else {
    PrintLiftRun(run, std::cout);
  }
  return 0;
}

struct SetOptions {
  std::string feature;
  std::optional<double> height, base;
  std::string rule;
  bool clear = false;

  // Heights past kMaxHeightM (higher than any mountain, deeper than any mine) are typing errors
  // that would make every later export fail.
  static constexpr double kMaxHeightM = 10000;
  void Check() const {
    if (!clear && !height && !base && rule.empty())
      FailUsage("say what to set: --height, --base or --rule (or --clear)");
    for (const auto& [flag, value] : {std::pair{"--height", height}, std::pair{"--base", base}}) {
      if (value && !(std::abs(*value) <= kMaxHeightM))
        FailUsage("{} {} is not a usable height: give metres within +-{}", flag, *value,
                  kMaxHeightM);
    }
  }
};

int RunSet(const Context& ctx, const SetOptions& o) {
  o.Check();
  lift::LiftOverride value;
  value.height_m = o.height;
  value.base_m = o.base;
  if (!o.rule.empty()) value.rule = o.rule;
  sql::Connection conn = ctx.Connect();
  sql::Transaction tx(conn);
  const lift::OverrideRow row = lift::SetOverride(conn, o.feature, value, o.clear);
  tx.Commit();
  if (o.clear) {
    std::cout << fmt::format(
        "cleared the override of feature {} ({}/{}); run geolift lift to apply\n", row.feature_id,
        row.layer, row.source_id);
  } else {
    std::cout << fmt::format(
        "feature {} ({}/{}): height {} base {} rule {}; run geolift lift to apply\n",
        row.feature_id, row.layer, row.source_id,
        row.height_m ? fmt::format("{} m", *row.height_m) : "-",
        row.base_m ? fmt::format("{} m", *row.base_m) : "-", row.rule.value_or("-"));
  }
  return 0;
}

int RunOverrides(const Context& ctx, bool json) {
  sql::Connection conn = ctx.Connect();
  const auto rows = lift::ListOverrides(conn);
  if (json) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto& r : rows) {
      out.push_back({{"feature_id", r.feature_id ? nlohmann::json(r.feature_id) : nlohmann::json()},
                     {"layer", r.layer},
                     {"source_path", r.source_path},
                     {"source_id", r.source_id},
                     {"height_m", r.height_m ? nlohmann::json(*r.height_m) : nlohmann::json()},
                     {"base_m", r.base_m ? nlohmann::json(*r.base_m) : nlohmann::json()},
                     {"rule", r.rule ? nlohmann::json(*r.rule) : nlohmann::json()}});
    }
    PrintJson(out);
    return 0;
  }
  std::cout << fmt::format("{} override(s)\n", rows.size());
  for (const auto& r : rows) {
    std::cout << fmt::format("  {:<8} {}/{}: height {} base {} rule {}{}\n",
                             r.feature_id ? std::to_string(r.feature_id) : "-", r.layer,
                             r.source_id, r.height_m ? fmt::format("{} m", *r.height_m) : "-",
                             r.base_m ? fmt::format("{} m", *r.base_m) : "-", r.rule.value_or("-"),
                             r.feature_id ? "" : "  (its feature is not in the project now)");
  }
  return 0;
}

// The rules a check reads which meshes are in the ground sheet by: the lift job's (--job), else
// the last lift run's, else the built-in ones.
lift::LiftRequest CheckRules(sql::Connection& conn, int64_t job_id) {
  lift::LiftRequest request;
  if (job_id > 0) {
    const sql::Result j = conn.Query(
        "SELECT kind, arguments->>'rules_yaml', arguments->>'rules_source' FROM jobs WHERE id = "
        "$1",
        job_id);
    if (j.Rows() == 0) Fail("--job {}: there is no such job", job_id);
    if (j.Text(0, 0) != "lift") Fail("--job {}: a {} job, not a lift job", job_id, j.Text(0, 0));
    request.rules_yaml = std::string(j.Text(0, 1));
    request.rules = lift::ParseRules(request.rules_yaml, std::string(j.Text(0, 2)));
    const sql::Result open = conn.Query(
        "SELECT count(*) FILTER (WHERE state <> 'done'), count(*) FILTER (WHERE state = "
        "'failed') FROM job_units WHERE job_id = $1",
        job_id);
    if (open.Int(0, 0) > 0)
      Fail("--job {}: {} unit(s) are not done ({} failed): the model is not whole yet", job_id,
           open.Int(0, 0), open.Int(0, 1));
    return request;
  }
  if (const auto last = lift::LastLiftRun(conn)) {
    request.rules_yaml = last->rules_yaml;
    request.rules = lift::ParseRules(last->rules_yaml, last->rules_source);
    return request;
  }
  return LiftRequestFor("");
}

struct CheckOptions {
  int64_t job_id = 0;
  bool json = false;
};

int RunCheck(const Context& ctx, const CheckOptions& o) {
  sql::Connection conn = ctx.Connect();
  sql::Transaction tx(conn);
  const lift::LiftRequest request = CheckRules(conn, o.job_id);
  const lift::LiftedModel model = lift::LoadModel(conn);
  // The ground sheet: the meshes of the rules that stitch (as the lift's sheet_features).
  std::vector<int64_t> sheet;
  lift::LiftReport report;
  for (const lift::FeatureMesh& m : model.meshes) {
    const auto rule = std::find_if(request.rules.rules.begin(), request.rules.rules.end(),
                                   [&](const lift::Rule& r) { return r.name == m.rule; });
    if (rule == request.rules.rules.end())
      Fail("the mesh of feature {} was lifted by a rule '{}' that {} does not have", m.feature_id,
           m.rule, request.rules.source);
    if (rule->stitch) sheet.push_back(m.feature_id);
    ++report.features_per_rule[m.rule];
    ++report.height_sources[m.height_source];
  }
  std::sort(sheet.begin(), sheet.end());
  lift::AddChecks(lift::CheckModel(model, sheet), report);
  report.features = static_cast<int64_t>(model.meshes.size());
  if (o.job_id > 0) {
    // The sharded lift's record, as a one-process lift records its run (its report counts the
    // stored meshes; the points it read are the job's).
    const sql::Result sources =
        conn.Query("SELECT arguments->'point_sources' FROM jobs WHERE id = $1", o.job_id);
    lift::RecordLiftRun(
        conn, request, report,
        nlohmann::json::parse(std::string(sources.Text(0, 0))).get<std::vector<std::string>>());
  }
  tx.Commit();
  const nlohmann::json j = {
      {"meshes", model.meshes.size()},     {"triangles", report.triangles},
      {"buildings", report.buildings},     {"closed_solids", report.closed_solids},
      {"open_solids", report.open_solids}, {"crack_edges", report.crack_edges},
      {"problems", report.problems}};
  if (o.json) {
    PrintJson(j);
  } else {
    std::cout << fmt::format(
        "{} meshes ({} triangles): {} of {} building solids closed, {} open; {} crack edges in the "
        "ground\n",
        model.meshes.size(), report.triangles, report.closed_solids, report.buildings,
        report.open_solids, report.crack_edges);
    for (const std::string& p : report.problems) std::cout << "  " << p << "\n";
  }
  return 0;
}

}  // namespace

void RegisterLiftCommands(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<LiftCommandOptions>();
  CLI::App* lift_app = app.add_subcommand(
      "lift", "Lift the map into 3D meshes by rules (buildings, ground, stairs)");
  lift_app->require_subcommand(0, 1);
  lift_app
      ->add_option("--rules", o->rules,
                   "YAML rule file (default: the built-in rules; see --print-default-rules)")
      ->check(CLI::ExistingFile);
  lift_app->add_option("--layer", o->layers, "Store meshes only for this layer (repeatable)");
  lift_app->add_option("--label", o->labels, "Store meshes only for this label (repeatable)");
  lift_app->add_flag("--print-default-rules", o->print_default_rules,
                     "Print the built-in rules (a documented YAML file) and exit");
  lift_app->add_flag("--json", o->json, "Print the lifting report as JSON");
  lift_app->footer(
      "\nBuildings become LoD1 solids (roof from a height attribute, levels, or the points inside "
      "the\n"
      "footprint; base at the terrain), ground surfaces follow their points (flat, tilted, per "
      "vertex or\n"
      "as a TIN) and are stitched to their neighbours, with vertical walls where heights jump. "
      "Every\n"
      "feature is lifted so that neighbours stitch alike; --layer/--label select what is stored.\n"
      "Corrections: geolift lift set FEATURE --height H (a building's height above its base, a\n"
      "surface's height) --base B --rule NAME; they win over every rule and survive re-lifts.\n\n"
      "  geolift lift --print-default-rules > rules.yaml    # edit, then:\n"
      "  geolift lift --rules rules.yaml");
  lift_app->callback([&ctx, o, lift_app] {
    if (!lift_app->get_subcommands().empty()) return;
    ctx.action = [&ctx, o] { return RunLift(ctx, *o); };
  });

  auto s = std::make_shared<SetOptions>();
  CLI::App* set =
      lift_app->add_subcommand("set", "Correct one feature by hand: height, base or rule");
  set->add_option("FEATURE", s->feature, "Feature id, or LAYER/SOURCE_ID")->required();
  set->add_option(
      "--height", s->height,
      "Buildings: roof height above the base (m); ground: the surface height (m); within +-10000");
  set->add_option("--base", s->base, "Buildings: the base height (m)");
  set->add_option("--rule", s->rule, "Lift with this rule");
  set->add_flag("--clear", s->clear, "Remove the feature's override");
  set->callback([&ctx, s] { ctx.action = [&ctx, s] { return RunSet(ctx, *s); }; });

  auto c = std::make_shared<CheckOptions>();
  CLI::App* check = lift_app->add_subcommand(
      "check", "Check the stored model: closed building solids, no crack in the ground");
  check->add_option("--job", c->job_id,
                    "A sharded lift's job (geolift jobs submit lift): all its units must be done; "
                    "records the run as geolift lift records its own");
  check->add_flag("--json", c->json, "As JSON");
  check->callback([&ctx, c] { ctx.action = [&ctx, c] { return RunCheck(ctx, *c); }; });

  auto json = std::make_shared<bool>(false);
  CLI::App* list = lift_app->add_subcommand("overrides", "List the manual corrections");
  list->add_flag("--json", *json, "As JSON");
  list->callback([&ctx, json] { ctx.action = [&ctx, json] { return RunOverrides(ctx, *json); }; });
}

}  // namespace geolift::cli
