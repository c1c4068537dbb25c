// The Slurm backend: the same runs as a job array (`sbatch --array`), each
// array task running one chunk of runs through the campaign's own `task`
// command into the same run folders as the local backend.
#pragma once

#include <iosfwd>
#include <string>
#include <vector>

#include "nmpcm/campaign/spec.hpp"

namespace nmpcm::campaign {

struct SlurmOptions {
  std::vector<std::string> self;  // the command that runs this tool: {exe} or {exe, "campaign"}
  std::string rig;                // the nmpcm-rig executable, as the compute nodes see it
  std::string partition;          // --partition (empty: the cluster's default)
  std::string time;               // --time per array task (empty: the partition's default)
  std::vector<std::string> sbatch_args;  // passed to sbatch verbatim
  int chunk = 1;                         // runs per array task
  std::string sbatch = "sbatch";         // the executables (found on PATH)
  std::string squeue = "squeue";
};

// Writes DIR/slurm/tasks-<stamp>.json (the run ids of each array task) and
// job-<stamp>.sh, submits the array with sbatch and returns the job id.
// Throws std::runtime_error with sbatch's message when the submission fails.
std::string slurm_submit(const std::string& dir, const std::vector<PlannedRun>& runs,
                         const std::vector<size_t>& todo, const std::string& campaign_name,
                         const SlurmOptions& opt, std::ostream& err);

// Polls squeue until the job has left the queue. Returns false when
// interrupted (SIGINT / SIGTERM; the job keeps running).
bool slurm_wait(const std::string& job_id, const SlurmOptions& opt, double poll_s,
                std::ostream& err);

// One array task: runs the chunk `index` of tasks_file (sequentially, or
// $SLURM_CPUS_PER_TASK at a time). Returns the number of runs it completed.
size_t slurm_task(const std::string& dir, const std::string& tasks_file, size_t index,
                  const std::string& rig, std::ostream& err);

}  // namespace nmpcm::campaign
