// Plans the Dock-Worker Robots example through the library, as a program that embeds hatp
// would: read the files, compile the model, plan for the team, print the streams.
//   plan_dwr DOMAIN.hatp PROBLEM.hatp ["Transport(C1,P21); Transport(C2,P22)"]
#include <fstream>
#include <iostream>
#include <sstream>

#include "hatp/plan_io.hpp"
#include "hatp/planning.hpp"

static std::string read(const char* path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

int main(int argc, char** argv) {
  if (argc < 3) return std::cerr << "usage: plan_dwr DOMAIN PROBLEM [GOAL]\n", 2;
  try {
    hatp::ModelInput input;
    input.domainName = argv[1];
    input.domainText = read(argv[1]);
    input.states = {{argv[2], read(argv[2])}};
    auto model = hatp::compileModel(input, hatp::FunctionRegistry());
    hatp::Goal goal =
        hatp::compileGoal(*model, argc > 3 ? argv[3] : "Transport(C1,P21); Transport(C2,P22)");
    hatp::State state(*model);
    hatp::PlanningRequest request;
    request.search.mode = hatp::SearchMode::Optimal;
    hatp::PlanningOutcome out = hatp::planForTeam(*model, state, goal, std::move(request));
    if (!out.result.plan) return std::cerr << "no plan\n", 1;
    std::cout << "cost " << out.json["cost"] << "\n";
    for (const auto& a : out.result.plan->actions) std::cout << actionText(*model, a) << "\n";
    for (const auto& [agent, actions] : out.json["streams"].items())
      std::cout << agent << ": " << actions.dump() << "\n";
    return 0;
  } catch (const hatp::DiagnosticError& e) {
    return std::cerr << e.what() << "\n", 1;
  }
}
