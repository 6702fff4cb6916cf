#include "jobs/slurm.h"

#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <sstream>

#include "core/error.h"
#include "core/process.h"

namespace fs = std::filesystem;

namespace geolift::jobs {

namespace {

// Slurm's partition names and time limits use letters, digits and these; refusing anything else
// keeps the #SBATCH lines lines of options (no newline, no second option smuggled in).
bool SlurmWord(const std::string& s, const std::string& extra) {
  return std::all_of(s.begin(), s.end(), [&](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || extra.find(c) != std::string::npos;
  });
}

// sbatch's path: found in PATH like the shell would.
fs::path FindSbatch() {
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path ? path : "/usr/bin:/bin");
  for (std::string dir; std::getline(dirs, dir, ':');) {
    const fs::path candidate = fs::path(dir.empty() ? "." : dir) / "sbatch";
    if (::access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  Fail("sbatch is not on PATH: is this a Slurm login node? (--dry-run prints the script)");
}

}  // namespace

void SlurmOptions::Check() const {
  if (workers < 1 || workers > 10000)
    FailUsage("--workers must be between 1 and 10000, not {}", workers);
  if (!SlurmWord(partition, "_-.,"))
    FailUsage("--partition '{}' is not a Slurm partition name (letters, digits, _ - . ,)",
              partition);
  if (!SlurmWord(time, ":-"))
    FailUsage("--time '{}' is not a Slurm time limit (MM, HH:MM:SS, D-HH:MM, ...)", time);
  if (!(grace_s >= 0 && grace_s <= 86400))
    FailUsage("--grace-s must be between 0 and 86400 seconds, not {}", grace_s);
  if (cpus_per_task < 0 || cpus_per_task > 4096)
    FailUsage("--cpus-per-task must be between 0 (the default) and 4096, not {}", cpus_per_task);
  if (!geolift.is_absolute() || !log_dir.is_absolute())
    Fail("internal: the geolift binary and the log folder must be absolute paths");
}

std::string ShellQuote(const std::string& word) {
  std::string out = "'";
  for (char c : word) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

std::string SbatchScript(const SlurmOptions& o, const std::string& job_id) {
  o.Check();
  std::string s = "#!/bin/bash\n";
  s += fmt::format("#SBATCH --job-name=geolift-job-{}\n", job_id);
  s += fmt::format("#SBATCH --array=0-{}\n", o.workers - 1);
  s += "#SBATCH --ntasks=1\n";
  if (o.cpus_per_task > 0) s += fmt::format("#SBATCH --cpus-per-task={}\n", o.cpus_per_task);
  if (!o.partition.empty()) s += fmt::format("#SBATCH --partition={}\n", o.partition);
  if (!o.time.empty()) s += fmt::format("#SBATCH --time={}\n", o.time);
  // sbatch reads #SBATCH paths unquoted: a folder with spaces would not do; the log folder is
  // made by geolift under the job's output folder.
  s += fmt::format("#SBATCH --output={}/job-{}-task-%a.log\n", o.log_dir.string(), job_id);
  s += "#SBATCH --export=ALL\n";
  s += fmt::format(
      "# geolift job {}: each array task is a worker claiming the job's units from the database\n"
      "# (a task that dies gives its unit back when its lease of {} s expires).\n",
      job_id, o.lease_s);
  s += "set -euo pipefail\n";
  s += ": \"${GEOLIFT_DB:?geolift: GEOLIFT_DB must name the database of the job (geolift slurm "
       "submit "
       "passes it)}\"\n";
  s += fmt::format("exec {} worker --job {} --lease-s {} --grace-s {}\n",
                   ShellQuote(o.geolift.string()), job_id, o.lease_s, o.grace_s);
  return s;
}

std::string SubmitSbatch(const fs::path& script, const std::string& db_url) {
  RunOptions run;
  run.env = {"GEOLIFT_DB=" + db_url};
  run.split_stderr = true;
  run.timeout_s = 60;
  const RunResult r = RunProcess({FindSbatch().string(), "--parsable", script.string()}, run);
  if (r.exit_code != 0)
    Fail("sbatch refused {}: {}", script.string(),
         r.error_output.empty() ? r.output : r.error_output);
  std::string id = r.output.substr(0, r.output.find_first_of(";\n"));
  if (id.empty()) Fail("sbatch printed no job id for {}", script.string());
  return id;
}

}  // namespace geolift::jobs
