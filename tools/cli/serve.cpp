// `blocks serve`: live advice sessions in the browser (tools/serve/), or a results folder's viewer.
// Parses the options, starts the server, and stops it cleanly on SIGINT or SIGTERM.
#include <pthread.h>
#include <signal.h>

#include <cstdio>
#include <thread>

#include "cli/commands.h"
#include "serve/server.h"

namespace blocks::tools {

namespace {

void RunServe(const serve::ServeOptions& o) {
  // The signals are taken by one thread (sigwait), which stops the server from outside a signal
  // handler; every other thread, the server's among them, inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGHUP);   // (a closed terminal: the sessions get their last line too)
  sigaddset(&signals, SIGUSR1);  // ends the waiting thread when the server stops by itself
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  serve::Server server(o);
  const int port = server.Bind();
  const std::string host = o.bind.find(':') != std::string::npos ? "[" + o.bind + "]" : o.bind;
  std::printf("serving %s on http://%s:%d/%s\n", o.results.empty() ? ("sessions of " + o.models).c_str() : o.results.c_str(),
              host.c_str(), port, o.token.empty() ? "" : ("?token=" + o.token).c_str());
  if (o.results.empty()) std::printf("sessions are written to %s/<participant>/<session>.jsonl\n", o.sessions.c_str());
  std::printf("Ctrl-C or SIGTERM stops it (live sessions get their last line)\n");
  std::fflush(stdout);
  int got = 0;
  std::thread waiter([&] {
    sigwait(&signals, &got);
    if (got != SIGUSR1) server.Stop();
  });
  server.Run();
  if (got == 0) pthread_kill(waiter.native_handle(), SIGUSR1);
  waiter.join();
  std::printf("stopped%s; every session line is on disk\n", got == SIGINT ? " (SIGINT)" : got == SIGTERM ? " (SIGTERM)" : got == SIGHUP ? " (SIGHUP)" : "");
  std::fflush(stdout);
}

}  // namespace

void RegisterServe(CLI::App* app) {
  auto* cmd = app->add_subcommand("serve", "Live advice sessions in the browser (--models), or a results folder's viewer (--results)");
  auto o = std::make_shared<serve::ServeOptions>();
  auto* models = cmd->add_option("--models", o->models, "Model directory the sessions use (an M5 directory takes advice)");
  auto* results = cmd->add_option("--results", o->results, "Serve this folder's viewer (blocks view DIR writes it), read-only");
  models->excludes(results);
  cmd->add_option("--port", o->port, "TCP port (0: any free one, printed)")->check(CLI::Range(0, 65535));
  cmd->add_option("--bind", o->bind, "Address to listen on; other than loopback only with --token");
  cmd->add_option("--sessions", o->sessions, "Folder of the session logs: SESSIONS/<participant>/<session>.jsonl");
  cmd->add_option("--token", o->token, "Every request must carry it (link ?token=T, then a cookie; or Authorization: Bearer T)");
  cmd->add_option("--allow-host", o->allow_hosts,
                  "A name requests may address the server by (HOST or HOST:PORT; repeat for more): a reverse proxy's. "
                  "Without it a loopback server answers only localhost, 127.0.0.1 and [::1] at its port")
      ->take_all();
  cmd->add_option("--data", o->data, "Data directory");
  cmd->add_option("--corrective", o->corrective, "Corrective grounding model for \"move it down\" (default DIR/corrective.blkm)");
  cmd->add_option("--advisor", o->advisor, "A pair that takes no advice (e.g. `train auto`) ranking the quadrants \"retry\" tries");
  AddAllowUnfinished(cmd, &o->allow_unfinished);
  cmd->add_flag("--no-follow", o->no_follow, "Use the network's advised prediction as it is (no FollowRestrictiveAdvice)");
  cmd->add_option("--workers", o->workers, "Threads that run moves and draw")->check(CLI::Range(1, 64));
  cmd->add_option("--queue", o->queue, "Requests that may wait for a worker; more are answered 503 with Retry-After")->check(CLI::Range(1, 100000));
  cmd->add_option("--max-sessions", o->max_sessions, "Live sessions at most; more are answered 503")->check(CLI::Range(1, 10000));
  cmd->add_option("--max-connections", o->max_connections, "Connections open at once; more are answered 503")->check(CLI::Range(1, 100000));
  cmd->add_option("--image-size", o->image_size, "Pixels of each view of a board image")->check(CLI::Range(64, 2048));
  cmd->add_option("--gif-size", o->gif_size, "Pixels of the move's animation")->check(CLI::Range(64, 2048));
  cmd->add_option("--idle-minutes", o->idle_minutes, "A live session idle this long is ended")->check(FiniteRange(0.1, 100000));
  cmd->add_option("--seed", o->seed, "Seed of the random boards");
  cmd->add_flag("--no-sync", [o](int64_t) { o->sync = false; }, "Do not flush each session line to disk before answering");
  cmd->callback([o] { RunServe(*o); });
}

}  // namespace blocks::tools
