// Sub-command registration: each cli/cmd_*.cpp adds its sub-commands to the app and an action
// to run when that sub-command was parsed. Actions return the exit code and throw hgf::Error.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <memory>
#include <utility>
#include <vector>

namespace hgf::cli {

struct Commands {
  std::vector<std::pair<CLI::App*, std::function<int()>>> list;
  void add(CLI::App* sub, std::function<int()> run) { list.emplace_back(sub, std::move(run)); }
};

void add_data_commands(CLI::App& app, Commands& cmds);   // synth, show, label-hograspnet
void add_model_commands(CLI::App& app, Commands& cmds);  // train, features
void add_eval_commands(CLI::App& app, Commands& cmds);  // sample, eval, sweep-guidance, emd, ablate
void add_deploy_commands(CLI::App& app, Commands& cmds);  // infer, example
void add_sim_commands(CLI::App& app, Commands& cmds);     // simulate
void add_serve_commands(CLI::App& app, Commands& cmds);   // serve

}  // namespace hgf::cli
