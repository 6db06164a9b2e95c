#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <vector>

namespace embody::apps {

// A subcommand: its CLI11 node and what runs when it is chosen (returns the exit code).
struct Command {
  CLI::App* app = nullptr;
  std::function<int()> run;
};

void registerCommands(CLI::App& app);
int runSelected(CLI::App& app);

}  // namespace embody::apps
