// `blocks view DIR`: writes the results viewer into DIR (view_site.h: DIR/index.html and DIR/view/),
// a static page that opens from disk, for any folder the program writes.
#include <chrono>
#include <cstdio>

#include "cli/commands.h"
#include "media/view_site.h"

namespace blocks::tools {

void RegisterView(CLI::App* app) {
  auto* cmd = app->add_subcommand(
      "view", "Write DIR/index.html, a static results viewer (summary, filters, search, paging, thumbnails, records) for a "
              "simulate, merge, score --physics, simulate --whole-tasks, task, episode or demo folder");
  auto dir = std::make_shared<std::string>();
  auto jobs = std::make_shared<int>(2);
  cmd->add_option("DIR", *dir, "The folder to view (the page and its files are written into it)")->required();
  cmd->add_option("--jobs", *jobs, "Threads making the thumbnails")->check(CLI::Range(1, 64));
  cmd->callback([dir, jobs] {
    const auto start = std::chrono::steady_clock::now();
    ViewOptions options;
    options.threads = *jobs;
    const ViewResult r = WriteView(*dir, options);
    for (const auto& n : r.notes) std::fprintf(stderr, "blocks: note: %s\n", n.c_str());
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::printf("wrote %s/index.html: %s folder, %zu rows, %d thumbnails made, %d kept (%.2f s)\n", dir->c_str(), r.kind.c_str(),
                r.entries, r.thumbs_written, r.thumbs_kept, seconds);
  });
}

}  // namespace blocks::tools
