// `blocks serve` through a real HTTP client on loopback (cpp-httplib's): every endpoint, hostile
// requests (path traversal, encoded slashes, NUL, symlinks, oversize and malformed bodies, unknown
// sessions, a wrong token), the bounded queue's 503, 20 sessions at once with no lost or duplicated
// line, and the program stopped by SIGTERM with every line on disk.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <thread>

#include <nlohmann/json.hpp>

#include "cli_run.h"
#include "data_dir.h"
#include "fixture_dir.h"
#include "tools/tiny_m5.h"
#include "serve/server.h"

// Last: it brings <resolv.h>, whose macro _res breaks Eigen headers included after it.
#include <httplib.h>

namespace blocks::tools::serve {
namespace test_serve {

namespace fs = std::filesystem;
using nlohmann::json;

const fs::path& Models() {
  static const fs::path dir = testing::CachedFixture("serve_m5", testing::BuildTinyM5);
  return dir;
}

fs::path Fresh(const std::string& name) {
  const fs::path p = testing::FreshTemp("blocks_serve_test_", name);
  fs::create_directories(p);
  return p;
}

// A server run in this process on a free loopback port.
struct Running {
  explicit Running(ServeOptions o) : options(std::move(o)) {
    if (options.sessions == "sessions") options.sessions = Fresh("sessions_" + std::to_string(counter++)).string();
    if (options.models.empty() && options.results.empty()) {
      options.models = Models().string();
      options.allow_unfinished = true;  // (hand-made models: no training log)
    }
    options.data = testing::DataDir().string();
    options.port = 0;
    server = std::make_unique<Server>(options);
    port = server->Bind();
    thread = std::thread([this] { server->Run(); });
  }
  ~Running() {
    server->Stop();
    thread.join();
  }
  httplib::Client Client() const {
    httplib::Client c("127.0.0.1", port);
    c.set_read_timeout(120);
    return c;
  }
  ServeOptions options;
  std::unique_ptr<Server> server;
  int port = 0;
  std::thread thread;
  static inline int counter = 0;
};

Running& Shared() {
  static Running* r = new Running(ServeOptions{});  // lives to the end of the binary
  return *r;
}

json Parse(const httplib::Result& r) {
  EXPECT_TRUE(r) << "no response";
  if (!r) return json();
  try {
    return json::parse(r->body);
  } catch (const std::exception&) {
    ADD_FAILURE() << "not JSON: " << r->body.substr(0, 300);
    return json();
  }
}

json Post(httplib::Client& c, const std::string& path, const json& body, int want = 200) {
  const auto r = c.Post(path.c_str(), body.dump(), "application/json");
  EXPECT_TRUE(r);
  if (!r) return json();
  EXPECT_EQ(r->status, want) << path << ": " << r->body.substr(0, 400);
  return Parse(r);
}

std::string StartSession(httplib::Client& c, const std::string& participant, int index = 3) {
  const json s = Post(c, "/api/sessions", {{"participant", participant}, {"split", "dev"}, {"index", index}});
  return s.value("session", "");
}

std::vector<json> ReadLog(const fs::path& file) {
  std::ifstream in(file);
  std::vector<json> lines;
  std::string text;
  while (std::getline(in, text)) lines.push_back(json::parse(text));  // throws on a torn line
  return lines;
}

TEST(ServePaths, ServedFilesStayInsideTheirFolder) {
  const fs::path root = Fresh("paths"), outside = Fresh("outside");
  fs::create_directories(root / "a");
  std::ofstream(root / "a" / "x.png") << "png";
  std::ofstream(root / "index.html") << "index";
  std::ofstream(root / ".lock") << "1";
  std::ofstream(outside / "secret.txt") << "secret";
  fs::create_symlink(outside / "secret.txt", root / "a" / "link.txt");
  fs::create_symlink(root / "a" / "x.png", root / "a" / "inside.png");
  std::string why;
  EXPECT_EQ(ResolveServedPath(root, "/files/a/x.png", "/files/", &why), fs::canonical(root / "a" / "x.png"));
  EXPECT_EQ(ResolveServedPath(root, "/files/a/x.png?t=1", "/files/", &why), fs::canonical(root / "a" / "x.png"));
  EXPECT_EQ(ResolveServedPath(root, "/files/", "/files/", &why), fs::canonical(root / "index.html"));
  EXPECT_EQ(ResolveServedPath(root, "/files/a/inside.png", "/files/", &why), fs::canonical(root / "a" / "x.png"));
  for (const std::string bad :
       {"/files/../outside/secret.txt", "/files/a/../../x", "/files/%2e%2e/x", "/files/a%2f..%2f..%2fsecret.txt",
        "/files/a%2Fx.png", "/files/a%5cx.png", "/files/a\\x.png", "/files/a/x.png%00.txt", "/files/a/link.txt",
        "/files/.lock", "/files/a/./x.png", "/files/a/%zz", "/files/a/%2", "/other/a/x.png", "/files/a/missing.png"}) {
    EXPECT_FALSE(ResolveServedPath(root, bad, "/files/", &why).has_value()) << bad;
    EXPECT_FALSE(why.empty()) << bad;
  }
  EXPECT_FALSE(ResolveServedPath(root, std::string("/files/a/x.png\0.txt", 20), "/files/", &why).has_value());
}

TEST(ServePaths, OnlyLoopbackAddressesAreLoopback) {
  for (const char* a : {"127.0.0.1", "127.1.2.3", "::1", "localhost"}) EXPECT_TRUE(IsLoopback(a)) << a;
  for (const char* a : {"0.0.0.0", "10.0.0.1", "192.168.1.2", "::", "example.com", ""}) EXPECT_FALSE(IsLoopback(a)) << a;
}

TEST(ServeStart, ANonLoopbackAddressWithoutATokenIsRefused) {
  ServeOptions o;
  o.models = Models().string();
  o.bind = "0.0.0.0";
  o.sessions = Fresh("refused").string();
  o.data = testing::DataDir().string();
  try {
    Server s(o);
    FAIL() << "bound 0.0.0.0 without a token";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("--token"), std::string::npos) << e.what();
  }
  o.token = "short";
  EXPECT_THROW(Server s(o), std::invalid_argument);  // a token of under 8 characters
}

TEST(ServeHttp, AWholeSessionThroughEveryEndpointIsLoggedLineByLine) {
  Running& srv = Shared();
  auto c = srv.Client();
  const json info = Parse(c.Get("/api/info"));
  EXPECT_EQ(info["takes_advice"], true);
  EXPECT_EQ(info["limits"]["instruction_chars"], 2000);
  const auto page = c.Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_NE(page->body.find("<script src=\"/app.js\">"), std::string::npos);
  for (const char* f : {"/app.js", "/style.css", "/sessions"}) {
    const auto r = c.Get(f);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << f;
  }

  const json start = Post(c, "/api/sessions", {{"participant", "p01"}, {"split", "dev"}, {"index", 5}});
  const std::string id = start["session"];
  ASSERT_FALSE(id.empty());
  EXPECT_EQ(start["board"]["index"], 5);
  ASSERT_TRUE(start["corpus"].is_object());
  const auto board = c.Get(start["images"]["board"].get<std::string>().c_str());
  ASSERT_TRUE(board);
  EXPECT_EQ(board->status, 200);
  EXPECT_EQ(board->get_header_value("Content-Type"), "image/png");

  const json ins = Post(c, "/api/sessions/" + id + "/instruction", {{"corpus", true}});
  EXPECT_EQ(ins["event"]["from"], "corpus");
  EXPECT_TRUE(ins["event"]["gold"].is_object());
  EXPECT_EQ(ins["instruction"], start["corpus"]["instruction"]);

  const json preview = Post(c, "/api/sessions/" + id + "/read", {{"text", "the target is in the lower left zork"}});
  EXPECT_EQ(preview["understood"], true);
  EXPECT_EQ(preview["kind"], "restrictive");
  EXPECT_EQ(preview["ignored_words"], json::array({"zork"}));
  EXPECT_FALSE(preview["cells"].empty());

  const json adv = Post(c, "/api/sessions/" + id + "/advice", {{"text", "The target is in the lower left."}});
  EXPECT_EQ(adv["event"]["used"], true);
  EXPECT_NE(adv["event"]["before"], adv["event"]["after"]);
  const json refused = Post(c, "/api/sessions/" + id + "/advice", {{"text", "not in the upper right"}});
  EXPECT_EQ(refused["event"]["used"], false);
  EXPECT_FALSE(refused["event"]["reading"]["refusal"].get<std::string>().empty());
  EXPECT_EQ(refused["event"]["before"], refused["event"]["after"]);
  const json corr = Post(c, "/api/sessions/" + id + "/advice", {{"text", "move it down a bit"}});
  EXPECT_EQ(corr["event"]["reading"]["kind"], "corrective");
  const json retry = Post(c, "/api/sessions/" + id + "/advice", {{"text", "retry"}});
  EXPECT_EQ(retry["event"]["event"], "retry");

  const json go = Post(c, "/api/sessions/" + id + "/go", json::object());
  EXPECT_EQ(go["event"]["event"], "go");
  EXPECT_TRUE(go["event"]["record"].contains("model_error"));
  const auto gif = c.Get(go["images"]["animation"].get<std::string>().c_str());
  ASSERT_TRUE(gif);
  EXPECT_EQ(gif->status, 200);
  EXPECT_EQ(gif->body.substr(0, 6), "GIF89a");
  EXPECT_EQ(go["moves"], 1);
  // The next move on the same board: the task's next recorded instruction.
  ASSERT_TRUE(go["corpus"].is_object());
  EXPECT_EQ(go["corpus"]["task_move"], start["board"]["move"].get<int>() + 1);
  Post(c, "/api/sessions/" + id + "/instruction", {{"text", "Move the top block to the left."}});
  Post(c, "/api/sessions/" + id + "/go", json::object());
  Post(c, "/api/sessions/" + id + "/end", json::object());
  Post(c, "/api/sessions/" + id + "/go", json::object(), 404);  // ended

  const std::vector<json> log = ReadLog(fs::path(srv.options.sessions) / "p01" / (id + ".jsonl"));
  std::vector<std::string> events;
  for (size_t i = 0; i < log.size(); ++i) {
    EXPECT_EQ(log[i]["seq"], i);
    EXPECT_EQ(log[i]["session"], id);
    EXPECT_EQ(log[i]["participant"], "p01");
    events.push_back(log[i]["event"]);
  }
  EXPECT_EQ(events, (std::vector<std::string>{"start", "instruction", "advice", "advice", "advice", "retry", "go", "instruction", "go", "end"}));
  EXPECT_EQ(log[2]["reading"]["understood"], true);
  EXPECT_EQ(log[6]["record"], go["event"]["record"]);

  const json list = Parse(c.Get("/api/sessions"));
  bool found = false;
  for (const json& row : list["sessions"])
    if (row["session"] == id) {
      found = true;
      EXPECT_EQ(row["moves"], 2);
      EXPECT_EQ(row["advice_refused"], 1);
      EXPECT_EQ(row["gold_moves"], 1);
      EXPECT_EQ(row["ended"], "ended by the participant");
      // The session's success rate over its gold moves (agent/success.h), as its record says.
      const bool succeeded = go["event"]["record"]["physics"]["success"].get<bool>();
      EXPECT_EQ(row["success"]["n"], 1);
      EXPECT_EQ(row["success"]["count"], succeeded ? 1 : 0);
      EXPECT_EQ(row["success"]["rate_percent"], succeeded ? 100.0 : 0.0);
      EXPECT_EQ(row["right_block"]["count"], go["event"]["record"]["physics"]["right_block"].get<bool>() ? 1 : 0);
    }
  EXPECT_TRUE(found);
  const auto raw = c.Get(("/files/p01/" + id + ".jsonl").c_str());
  ASSERT_TRUE(raw);
  EXPECT_EQ(raw->status, 200);
}

TEST(ServeHttp, HostileRequestsAreRefusedWithAMessage) {
  Running& srv = Shared();
  auto c = srv.Client();
  const fs::path outside = Fresh("hostile_outside");
  std::ofstream(outside / "secret.txt") << "top secret";
  fs::create_directories(fs::path(srv.options.sessions) / "p02");
  fs::create_symlink(outside / "secret.txt", fs::path(srv.options.sessions) / "p02" / "link.png");
  const std::string rel = fs::relative(outside / "secret.txt", srv.options.sessions).string();
  for (const std::string& path : std::vector<std::string>{"/files/../" + rel, "/files/..%2f" + rel, "/files/%2e%2e/" + rel, "/files/p02%2Flink.png",
                                 "/files/p02/link.png", "/files/p02/x%00.png", "/files/%2e%2e%2f%2e%2e%2fetc%2fpasswd",
                                 "/files/..\\..\\etc\\passwd", "/files//etc/passwd", "/files/p02/.hidden"}) {
    const auto r = c.Get(path.c_str());
    ASSERT_TRUE(r) << path;
    EXPECT_NE(r->status, 200) << path;
    EXPECT_EQ(r->body.find("top secret"), std::string::npos) << path;
    EXPECT_EQ(r->body.find("root:"), std::string::npos) << path;
    EXPECT_TRUE(json::parse(r->body).contains("error")) << path << ": " << r->body;
  }
  const std::string id = StartSession(c, "p02");
  const std::string base = "/api/sessions/" + id;
  // Bodies: oversize, malformed, duplicate keys, wrong types, text over the limits.
  const auto big = c.Post((base + "/advice").c_str(), std::string(70 * 1024, 'a'), "application/json");
  ASSERT_TRUE(big);
  EXPECT_EQ(big->status, 413);
  Post(c, base + "/instruction", {{"text", std::string(2001, 'x')}}, 413);
  std::string at_limit;  // exactly the limit, of words the models know (an instruction of none is refused)
  while (at_limit.size() < 1990) at_limit += "block ";
  at_limit.resize(2000, '.');
  Post(c, base + "/instruction", {{"text", at_limit}}, 200);  // exactly the limit is taken
  Post(c, base + "/advice", {{"text", std::string(501, 'a')}}, 413);
  const json long_advice = Post(c, base + "/advice", {{"text", std::string(300, 'a')}}, 200);  // taken, then refused by the reader
  EXPECT_EQ(long_advice["event"]["used"], false);
  for (const std::string bad : {"{", "[1, 2]", "{\"text\": \"a\", \"text\": \"b\"}", "\"text\"", "{\"text\": 5}", "{\"text\": \"\\ud800\"}"}) {
    const auto r = c.Post((base + "/advice").c_str(), bad, "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400) << bad << ": " << r->body;
    EXPECT_TRUE(json::parse(r->body).contains("error")) << bad;
  }
  const auto bad_utf8 = c.Post((base + "/instruction").c_str(), std::string("{\"text\": \"\xff\xfe\"}"), "application/json");
  ASSERT_TRUE(bad_utf8);
  EXPECT_EQ(bad_utf8->status, 400);
  Post(c, base + "/instruction", {{"text", "   "}}, 400);  // empty instruction
  Post(c, base + "/instruction", {{"corpus", "yes"}}, 400);
  Post(c, "/api/sessions/nosuchsession/go", json::object(), 404);
  Post(c, "/api/sessions/nosuchsession/instruction", {{"text", "Move it."}}, 404);
  const auto r404 = c.Get("/api/sessions/nosuchsession");
  ASSERT_TRUE(r404);
  EXPECT_EQ(r404->status, 404);
  // Starting: bad participant names (a path among them), splits, indices.
  for (const json& bad : {json{{"participant", "../etc"}}, json{{"participant", "a/b"}}, json{{"participant", ""}},
                         json{{"participant", std::string(65, 'a')}}, json{{"participant", "p"}, {"split", "nosuch"}},
                         json{{"participant", "p"}, {"index", -1}}, json{{"participant", "p"}, {"split", "dev"}, {"index", 100000}},
                         json{{"participant", "p"}, {"index", 1.5}}, json{{"split", "dev"}}})
    Post(c, "/api/sessions", bad, 400);
  EXPECT_FALSE(fs::exists(fs::path(srv.options.sessions).parent_path() / "etc"));
  const auto unknown = c.Get("/nosuch/page");
  ASSERT_TRUE(unknown);
  EXPECT_EQ(unknown->status, 404);
}

TEST(ServeHttp, TheTokenIsRequiredWhenGiven) {
  ServeOptions o;
  o.token = "s3cret-token";
  Running srv(o);
  auto c = srv.Client();
  for (const char* p : {"/", "/api/info", "/app.js"}) {
    const auto r = c.Get(p);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 401) << p;
  }
  EXPECT_EQ(c.Post("/api/sessions", json{{"participant", "p"}}.dump(), "application/json")->status, 401);
  EXPECT_EQ(c.Get("/api/info", {{"Authorization", "Bearer wrong-token!"}})->status, 401);
  EXPECT_EQ(c.Get("/api/info", {{"Cookie", "blocks_token=s3cret-tokeX"}})->status, 401);
  EXPECT_EQ(c.Get("/api/info?token=s3cret-tokex")->status, 401);
  EXPECT_EQ(c.Get("/api/info", {{"Authorization", "Bearer s3cret-token"}})->status, 200);
  EXPECT_EQ(c.Get("/api/info", {{"Cookie", "a=b; blocks_token=s3cret-token"}})->status, 200);
  const auto link = c.Get("/?token=s3cret-token");  // the participant's link: a cookie, and the address without it
  ASSERT_TRUE(link);
  EXPECT_EQ(link->status, 303);
  EXPECT_NE(link->get_header_value("Set-Cookie").find("blocks_token=s3cret-token"), std::string::npos);
  EXPECT_NE(link->get_header_value("Set-Cookie").find("HttpOnly"), std::string::npos);
}

TEST(ServeHttp, AFullQueueAnswers503WithRetryAfter) {
  ServeOptions o;
  o.workers = 1;
  o.queue = 1;
  Running srv(o);
  std::vector<std::string> ids;
  {
    auto c = srv.Client();
    for (int i = 0; i < 8; ++i) {
      // Starting also draws on the one worker: retry the start until it gets through.
      json s;
      for (int t = 0; t < 50; ++t) {
        const auto r = c.Post("/api/sessions", json{{"participant", "q"}, {"split", "dev"}, {"index", i}}.dump(), "application/json");
        ASSERT_TRUE(r);
        if (r->status == 200) {
          s = json::parse(r->body);
          break;
        }
      }
      ids.push_back(s.value("session", ""));
      Post(c, "/api/sessions/" + ids.back() + "/instruction", {{"corpus", true}});
    }
  }
  std::atomic<int> ok{0}, busy{0}, other{0};
  std::vector<std::thread> threads;
  for (const std::string& id : ids)
    threads.emplace_back([&, id] {
      auto c = srv.Client();
      const auto r = c.Post(("/api/sessions/" + id + "/go").c_str(), "{}", "application/json");
      if (r && r->status == 200) {
        ++ok;
      } else if (r && r->status == 503) {
        EXPECT_EQ(r->get_header_value("Retry-After"), "1");
        EXPECT_NE(json::parse(r->body)["error"].get<std::string>().find("busy"), std::string::npos);
        ++busy;
      } else {
        ++other;
      }
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(other, 0);
  EXPECT_GE(ok, 1);
  EXPECT_GE(busy, 1);  // 8 moves at once on one worker with one place in its queue
}

// A connected socket that sends nothing: it holds a connection thread (or a place in the queue)
// until the server's keep-alive wait (2 s) gives up on it.
int SilentConnection(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  EXPECT_EQ(::connect(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a), 0);
  return fd;
}

TEST(ServeHttp, AConnectionOverTheBoundIsAnswered503NotDropped) {
  ServeOptions o;
  o.http_threads = 1;  // 1 connection served, 4 waiting; the rest are refused with a 503
  Running srv(o);
  std::vector<int> silent;
  for (int i = 0; i < 5; ++i) {
    silent.push_back(SilentConnection(srv.port));
    std::this_thread::sleep_for(std::chrono::milliseconds(60));  // (accepted, and the first taken by its thread)
  }
  {
    auto c = srv.Client();
    const auto r = c.Get("/api/info");
    ASSERT_TRUE(r) << "a connection over the bound went unanswered";
    EXPECT_EQ(r->status, 503);
    EXPECT_EQ(r->get_header_value("Retry-After"), "1");
    EXPECT_EQ(r->get_header_value("Connection"), "close");
    EXPECT_NE(Parse(r)["error"].get<std::string>().find("connections open already"), std::string::npos) << r->body;
  }
  for (const int fd : silent) ::close(fd);
  // Once they are gone the server answers again (a client retries after Retry-After).
  int status = 0;
  for (int attempt = 0; attempt < 50 && status != 200; ++attempt) {
    auto c = srv.Client();
    const auto r = c.Get("/api/info");
    status = r ? r->status : -1;
    if (status != 200) std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  EXPECT_EQ(status, 200);
}

TEST(ServeHttp, TwentySessionsAtOnceLoseAndDuplicateNoLine) {
  Running& srv = Shared();
  constexpr int kSessions = 20, kMoves = 2;
  std::vector<std::string> ids(kSessions);
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int i = 0; i < kSessions; ++i)
    threads.emplace_back([&, i] {
      auto c = srv.Client();
      // A request answered 503 (a full work or connection queue) is sent again after a pause, as a
      // client of a bounded server does; anything else not 200, or no answer, is a failure.
      auto post = [&](const std::string& path, const json& body) {
        for (int attempt = 0; attempt < 600; ++attempt) {
          const auto r = c.Post(path.c_str(), body.dump(), "application/json");
          if (!r) {
            ++failures;
            return json::object();
          }
          if (r->status == 503) {
            std::this_thread::sleep_for(std::chrono::milliseconds(200));
            continue;
          }
          if (r->status != 200) ++failures;
          return json::parse(r->body);
        }
        ++failures;
        return json::object();
      };
      const json started = post("/api/sessions", {{"participant", "c" + std::to_string(i % 4)}, {"split", "dev"}, {"index", 20 + i}});
      ids[static_cast<size_t>(i)] = started.is_object() ? started.value("session", "") : "";
      const std::string base = "/api/sessions/" + ids[static_cast<size_t>(i)];
      for (int m = 0; m < kMoves; ++m) {
        post(base + "/instruction", {{"corpus", true}});
        post(base + "/advice", {{"text", "the target is in the upper right"}});
        post(base + "/go", json::object());
      }
      post(base + "/end", json::object());
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(failures, 0);
  std::set<std::string> distinct(ids.begin(), ids.end());
  EXPECT_EQ(distinct.size(), static_cast<size_t>(kSessions));
  for (int i = 0; i < kSessions; ++i) {
    const std::vector<json> log = ReadLog(fs::path(srv.options.sessions) / ("c" + std::to_string(i % 4)) / (ids[static_cast<size_t>(i)] + ".jsonl"));
    ASSERT_EQ(log.size(), static_cast<size_t>(2 + 3 * kMoves)) << ids[static_cast<size_t>(i)];
    for (size_t k = 0; k < log.size(); ++k) {
      EXPECT_EQ(log[k]["seq"], k);
      EXPECT_EQ(log[k]["session"], ids[static_cast<size_t>(i)]);  // no line of another session
    }
  }
}

TEST(ServeResults, AResultsFolderIsServedReadOnlyAndNothingOutsideIt) {
  const fs::path dir = Fresh("results"), outside = Fresh("results_outside");
  fs::create_directories(dir / "images");
  std::ofstream(dir / "index.html") << "<html>viewer</html>";
  std::ofstream(dir / "images" / "episode_1.png") << "png";
  std::ofstream(dir / "episodes.jsonl") << "{}\n";
  std::ofstream(outside / "secret.txt") << "top secret";
  fs::create_symlink(outside / "secret.txt", dir / "images" / "s.png");
  ServeOptions o;
  o.results = dir.string();
  Running srv(o);
  auto c = srv.Client();
  const auto index = c.Get("/");
  ASSERT_TRUE(index);
  EXPECT_EQ(index->status, 200);
  EXPECT_EQ(index->body, "<html>viewer</html>");
  EXPECT_EQ(index->get_header_value("Content-Type"), "text/html; charset=utf-8");
  EXPECT_EQ(c.Get("/images/episode_1.png")->get_header_value("Content-Type"), "image/png");
  EXPECT_EQ(c.Get("/episodes.jsonl")->status, 200);
  EXPECT_EQ(c.Get("/images/")->status, 404);  // a folder without index.html
  for (const std::string& bad : std::vector<std::string>{"/../" + outside.filename().string() + "/secret.txt", "/images/s.png", "/%2e%2e/x", "/images%2fepisode_1.png",
                                "/images/episode_1.png%00", "/.lock"}) {
    const auto r = c.Get(bad.c_str());
    ASSERT_TRUE(r) << bad;
    EXPECT_NE(r->status, 200) << bad;
    EXPECT_EQ(r->body.find("top secret"), std::string::npos) << bad;
  }
  EXPECT_EQ(c.Post("/index.html", "x", "text/plain")->status, 405);
  EXPECT_EQ(c.Delete("/index.html")->status, 405);
  EXPECT_TRUE(fs::exists(dir / "index.html"));
  ServeOptions none;
  none.results = outside.string();  // no index.html: refused at start
  EXPECT_THROW(Server s(none), std::runtime_error);
}

#ifdef BLOCKS_BINARY
// The program: SIGTERM stops it cleanly, each live session's last line ("end", "server stopped")
// on disk and every line whole.
TEST(ServeProgram, SigtermStopsItWithEveryLineOnDisk) {
  const fs::path sessions = Fresh("sigterm"), out = Fresh("sigterm_out") / "stdout.txt";
  const std::string cmd = std::string(BLOCKS_BINARY) + " serve --allow-unfinished --port 0 --models " + Models().string() + " --sessions " +
                          sessions.string() + " --data " + testing::DataDir().string() + " > " + out.string() + " 2>&1 & echo $!";
  FILE* p = popen(cmd.c_str(), "r");
  int pid = 0;
  ASSERT_EQ(fscanf(p, "%d", &pid), 1);
  pclose(p);
  int port = 0;
  for (int i = 0; i < 3000 && port == 0 && kill(pid, 0) == 0; ++i) {
    std::ifstream in(out);
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const size_t at = text.find("http://127.0.0.1:");
    if (at != std::string::npos) port = std::atoi(text.c_str() + at + 17);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_GT(port, 0) << "the server did not start";
  httplib::Client c("127.0.0.1", port);
  c.set_read_timeout(120);
  const std::string a = StartSession(c, "t1"), b = StartSession(c, "t2");
  Post(c, "/api/sessions/" + a + "/instruction", {{"corpus", true}});
  Post(c, "/api/sessions/" + a + "/go", json::object());
  Post(c, "/api/sessions/" + b + "/instruction", {{"text", "Move the red block left."}});
  ASSERT_EQ(kill(pid, SIGTERM), 0);
  testing::WaitGone(pid);
  EXPECT_NE(kill(pid, 0), 0) << "still running after SIGTERM";
  std::ifstream in(out);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("stopped (SIGTERM)"), std::string::npos) << text;
  const auto la = ReadLog(sessions / "t1" / (a + ".jsonl")), lb = ReadLog(sessions / "t2" / (b + ".jsonl"));
  ASSERT_EQ(la.size(), 4u);
  EXPECT_EQ(la.back()["event"], "end");
  EXPECT_EQ(la.back()["reason"], "server stopped");
  ASSERT_EQ(lb.size(), 3u);
  EXPECT_EQ(lb.back()["reason"], "server stopped");
}
#endif

}  // namespace test_serve
}  // namespace blocks::tools::serve
