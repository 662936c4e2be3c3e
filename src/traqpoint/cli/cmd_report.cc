// `traqpoint report RUN_DIRS... --out DIR`: tables and plots of evaluation runs.
#include <cstdio>

#include "traqpoint/cli/command.h"
#include "traqpoint/eval/report.h"

namespace traqpoint::cli {
namespace {

std::function<int()> SetupReport(CLI::App& app) {
  auto runs = std::make_shared<std::vector<std::filesystem::path>>();
  auto out = std::make_shared<std::filesystem::path>();
  app.add_option("runs", *runs, "Run folders written by `traqpoint eval ...`")->required();
  app.add_option("--out", *out, "Output folder (report.md and PNGs)")->required();
  return [runs, out]() {
    std::printf("%s", WriteReport(*runs, *out).c_str());
    std::printf("wrote %s/report.md\n", out->string().c_str());
    return 0;
  };
}

TRAQPOINT_COMMAND("report", "Render the tables and plots of evaluation runs into one folder",
                  SetupReport);

}  // namespace
}  // namespace traqpoint::cli
