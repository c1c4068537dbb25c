// `nmpcm-rig campaign ...` as a function (docs/campaigns.md).
#pragma once

#include <iosfwd>

namespace nmpcm::campaign {

// The campaign command line:
//   campaign SPEC.json --out DIR [--jobs N] [--limit N] [--dry-run] [--junit FILE]
//            [--backend local|slurm] [--rig PATH] [--partition P] [--time T]
//            [--sbatch-arg ARG]... [--chunk K] [--no-wait]
//   campaign collect DIR [--junit FILE] [--rig PATH]
//   campaign task DIR --tasks FILE [--index I] --rig PATH   (a Slurm array task)
// argv[0] is the subcommand's name ("campaign"); the Slurm tasks call back
// `/proc/self/exe campaign task ...` (nmpcm-rig's subcommand).
// Exit status: 0 every gate holds (or: listed, submitted without waiting);
// 1 a gate fails or the campaign could not run; 2 bad usage or a bad spec;
// 128 + signal when interrupted (a second invocation resumes).
int run_campaign_cli(int argc, char** argv, std::ostream& out, std::ostream& err);

}  // namespace nmpcm::campaign
