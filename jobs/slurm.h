// `geolift slurm submit`: an sbatch job array whose tasks each run `geolift worker --job ID`
// against the database the submitting command used. The database URL is not written into the
// script (it may hold a password): sbatch passes the submitter's environment on, GEOLIFT_DB with
// it, and the script refuses to start without it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

namespace geolift::jobs {

struct SlurmOptions {
  int workers = 2;        // array tasks
  std::string partition;  // empty: the cluster's default
  std::string time;       // the tasks' limit, sbatch's forms (MM, HH:MM:SS, D-HH); empty: default
  int cpus_per_task = 0;  // 0: sbatch's default
  double lease_s = 60;    // the workers' --lease-s
  // The workers' --grace-s: Slurm's SIGTERM (time limit, scancel) is followed by SIGKILL after the
  // cluster's KillWait (30 s by default), so a unit given longer would be killed, not handed back.
  double grace_s = 20;
  std::filesystem::path geolift;  // the geolift binary the tasks run (absolute)
  std::filesystem::path log_dir;  // the tasks' stdout and stderr (absolute)

  // A UsageError naming the option: workers 1..10000, partition and time in sbatch's characters.
  void Check() const;
};

// The script for job `job_id` ("JOB_ID" in a dry run, before the job exists).
std::string SbatchScript(const SlurmOptions& options, const std::string& job_id);

// A word for a POSIX shell: single-quoted, with ' written as '\''.
std::string ShellQuote(const std::string& word);

// Runs `sbatch --parsable SCRIPT` with GEOLIFT_DB=`db_url` in its environment; returns Slurm's job
// id. An Error with sbatch's own message when it refuses.
std::string SubmitSbatch(const std::filesystem::path& script, const std::string& db_url);

}  // namespace geolift::jobs
