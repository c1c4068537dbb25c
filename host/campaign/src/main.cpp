// nmpcm-campaign: the campaign command line on its own (nmpcm-rig campaign is the same function).
#include <iostream>

#include "nmpcm/campaign/cli.hpp"

int main(int argc, char** argv) { return nmpcm::campaign::run_campaign_cli(argc, argv, std::cout, std::cerr); }
