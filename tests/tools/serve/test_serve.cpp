// `blocks serve` through a real HTTP client on loopback (cpp-httplib's): every endpoint, hostile
// requests (path traversal, encoded slashes, NUL, symlinks, oversize and malformed bodies, unknown
// sessions, a wrong token), the bounded queue's 503, 20 sessions at once with no lost or duplicated
// line, and the program stopped by SIGTERM with every line on disk.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/time.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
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

// Each session's key, as its start gave it: the helpers below send it with every request for the
// session, as the page does.
std::mutex keys_mu;
std::map<std::string, std::string> keys;

httplib::Headers KeyFor(const std::string& path) {
  const std::string prefix = "/api/sessions/";
  if (path.rfind(prefix, 0) != 0) return {};
  const std::string id = path.substr(prefix.size(), path.find('/', prefix.size()) - prefix.size());
  const std::lock_guard<std::mutex> lock(keys_mu);
  const auto it = keys.find(id);
  return it == keys.end() ? httplib::Headers{} : httplib::Headers{{"X-Session-Key", it->second}};
}

httplib::Result KeyedPost(httplib::Client& c, const std::string& path, const std::string& body, const char* type = "application/json") {
  auto r = c.Post(path.c_str(), KeyFor(path), body, type);
  if (r && r->status == 200 && path == "/api/sessions") {
    const json j = json::parse(r->body, nullptr, false);
    if (j.is_object() && j.contains("key")) {
      const std::lock_guard<std::mutex> lock(keys_mu);
      keys[j["session"].get<std::string>()] = j["key"].get<std::string>();
    }
  }
  return r;
}

json Post(httplib::Client& c, const std::string& path, const json& body, int want = 200) {
  const auto r = KeyedPost(c, path, body.dump());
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
  const Folder folder = Folder::Open(root);
  std::string why;
  auto read = [&](const std::string& target) { return ReadServedFile(folder, target, "/files/", &why); };
  EXPECT_EQ(read("/files/a/x.png"), "png");
  EXPECT_EQ(read("/files/a/x.png?t=1"), "png");
  EXPECT_EQ(read("/files/"), "index");
  fs::create_symlink("x.png", root / "a" / "relative.png");
  EXPECT_EQ(read("/files/a/relative.png"), "png");  // a relative symlink that stays inside
  for (const std::string bad :
       {"/files/../outside/secret.txt", "/files/a/../../x", "/files/%2e%2e/x", "/files/a%2f..%2f..%2fsecret.txt",
        "/files/a%2Fx.png", "/files/a%5cx.png", "/files/a\\x.png", "/files/a/x.png%00.txt", "/files/a/link.txt",
        "/files/.lock", "/files/a/./x.png", "/files/a/inside.png" /* absolute, though inside */, "/files/a/%zz", "/files/a/%2", "/other/a/x.png", "/files/a/missing.png"}) {
    EXPECT_FALSE(read(bad).has_value()) << bad;
    EXPECT_FALSE(why.empty()) << bad;
  }
  EXPECT_FALSE(read(std::string("/files/a/x.png\0.txt", 20)).has_value());
}

// A folder swapped for a symlink to /etc while files are served from it: never a byte from outside
// (the file is opened from the served folder's descriptor, in one step).
TEST(ServePaths, AFolderSwappedForASymlinkMidRequestServesNothingOutside) {
  const fs::path root = Fresh("swap");
  fs::create_directories(root / "real");
  std::ofstream(root / "real" / "passwd") << "ours";
  const Folder folder = Folder::Open(root);
  std::atomic<bool> done{false};
  std::thread swapper([&] {
    std::error_code ec;
    while (!done) {
      fs::rename(root / "real", root / "aside", ec);
      fs::create_directory_symlink("/etc", root / "real", ec);
      fs::remove(root / "real", ec);
      fs::rename(root / "aside", root / "real", ec);
    }
  });
  int outside = 0, ours = 0;
  for (int i = 0; i < 4000; ++i) {
    std::string why;
    const auto bytes = ReadServedFile(folder, "/files/real/passwd", "/files/", &why);
    if (bytes && *bytes == "ours") ++ours;
    else if (bytes) ++outside;
  }
  done = true;
  swapper.join();
  EXPECT_EQ(outside, 0);
  EXPECT_GT(ours, 0);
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
  const auto big = KeyedPost(c, base + "/advice", std::string(70 * 1024, 'a'));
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
    const auto r = KeyedPost(c, base + "/advice", bad);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400) << bad << ": " << r->body;
    EXPECT_TRUE(json::parse(r->body).contains("error")) << bad;
  }
  const auto bad_utf8 = KeyedPost(c, base + "/instruction", std::string("{\"text\": \"\xff\xfe\"}"));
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
        const auto r = KeyedPost(c, "/api/sessions", json{{"participant", "q"}, {"split", "dev"}, {"index", i}}.dump());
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
      const auto r = KeyedPost(c, "/api/sessions/" + id + "/go", "{}");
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

// A connected socket that sends nothing: it holds one of the server's connections until the
// front's idle wait (5 s) gives up on it.
int SilentConnection(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  EXPECT_EQ(::connect(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a), 0);
  return fd;
}

// Sends `bytes` on a fresh connection and returns what comes back until the server closes it (or
// `wait_s` passes).
std::string Exchange(int port, const std::string& bytes, double wait_s = 5) {
  const int fd = SilentConnection(port);
  timeval tv{static_cast<time_t>(wait_s), static_cast<suseconds_t>((wait_s - static_cast<int>(wait_s)) * 1e6)};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  EXPECT_EQ(::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL), static_cast<ssize_t>(bytes.size()));
  std::string got;
  char buf[4096];
  for (;;) {
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    got.append(buf, static_cast<size_t>(n));
  }
  ::close(fd);
  return got;
}

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

TEST(ServeHttp, AConnectionOverTheBoundIsAnswered503NotDropped) {
  ServeOptions o;
  o.max_connections = 5;
  Running srv(o);
  std::vector<int> silent;
  for (int i = 0; i < 5; ++i) silent.push_back(SilentConnection(srv.port));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // (accepted)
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

// Slowloris: 50 connections each sending a header line every second hold no thread, so another
// client is answered at once; each slow one is answered 408 when its request's 10 s are up.
TEST(ServeHttp, FiftySlowClientsDoNotDelayAnother) {
  ServeOptions o;
  o.request_seconds = 4;
  Running srv(o);
  std::vector<int> slow;
  for (int i = 0; i < 50; ++i) {
    slow.push_back(SilentConnection(srv.port));
    const std::string start = "GET /api/info HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(srv.port) + "\r\n";
    ::send(slow.back(), start.data(), start.size(), MSG_NOSIGNAL);
  }
  std::atomic<bool> done{false};
  std::thread drip([&] {
    while (!done) {
      for (const int fd : slow) ::send(fd, "X-Slow: 1\r\n", 11, MSG_NOSIGNAL);
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
    }
  });
  for (int k = 0; k < 3; ++k) {
    auto c = srv.Client();
    const auto t = std::chrono::steady_clock::now();
    const auto r = c.Get("/api/info");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200);
    EXPECT_LT(SecondsSince(t), 1.0) << "a normal request waited behind 50 slow ones";
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
  }
  // The slow ones: 408 once their time is up, naming it.
  timeval tv{8, 0};
  ::setsockopt(slow[0], SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  char buf[2048] = {};
  const ssize_t n = ::recv(slow[0], buf, sizeof buf - 1, 0);
  done = true;
  drip.join();
  ASSERT_GT(n, 0);
  EXPECT_NE(std::string(buf).find("408"), std::string::npos) << buf;
  EXPECT_NE(std::string(buf).find("to arrive"), std::string::npos) << buf;
  for (const int fd : slow) ::close(fd);
}

// Bodies are bounded however they are framed, and refused as soon as the head says so: a
// Content-Length or a chunk size over 64 KB is answered 413 before any of the body is sent.
TEST(ServeHttp, EveryBodyIsBoundedHoweverItIsSentAndRefusedBeforeItIsRead) {
  Running& srv = Shared();
  const std::string host = "Host: 127.0.0.1:" + std::to_string(srv.port) + "\r\n";
  const auto t = std::chrono::steady_clock::now();
  const std::string big = Exchange(srv.port, "POST /api/sessions HTTP/1.1\r\n" + host +
                                                 "Content-Type: application/json\r\nContent-Length: 400000000\r\n\r\n{");
  EXPECT_NE(big.find("413"), std::string::npos) << big;
  EXPECT_NE(big.find("at most 64 KB"), std::string::npos) << big;
  const std::string chunk = Exchange(srv.port, "POST /api/sessions HTTP/1.1\r\n" + host +
                                                   "Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n10000000\r\n{");
  EXPECT_NE(chunk.find("413"), std::string::npos) << chunk;
  EXPECT_LT(SecondsSince(t), 3.0) << "a refused body was waited for";
  // Many small chunks add up past the limit too.
  std::string chunks;
  for (int i = 0; i < 80; ++i) chunks += "400\r\n" + std::string(1024, ' ') + "\r\n";
  const std::string many = Exchange(srv.port, "POST /api/sessions HTTP/1.1\r\n" + host +
                                                  "Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n" + chunks);
  EXPECT_NE(many.find("413"), std::string::npos) << many.substr(0, 300);
  // Ambiguous framing, folded headers, unknown codings, huge heads.
  for (const auto& [head, status] : std::vector<std::pair<std::string, std::string>>{
           {"Content-Length: 5\r\nTransfer-Encoding: chunked\r\n", "400"},
           {"Content-Length: 5\r\nContent-Length: 6\r\n", "400"},
           {"Content-Length: -1\r\n", "400"},
           {"Transfer-Encoding: gzip\r\n", "501"},
           {"X-A: b\r\n folded\r\n", "400"},
           {"X-Big: " + std::string(20000, 'a') + "\r\n", "431"}}) {
    const std::string r = Exchange(srv.port, "POST /api/sessions HTTP/1.1\r\n" + host + head + "\r\n");
    EXPECT_EQ(r.substr(9, 3), status) << head.substr(0, 60) << ": " << r.substr(0, 200);
    EXPECT_NE(r.find("\"error\""), std::string::npos) << r.substr(0, 200);
  }
  // Many ranges of one file would make an answer many times its size: one range at most.
  const std::string ranges = Exchange(srv.port, "GET /app.js HTTP/1.1\r\n" + host + "Range: bytes=0-,0-,0-\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(ranges.substr(9, 3), "416") << ranges.substr(0, 200);
  // A media type that only begins like JSON is not JSON.
  const std::string jsonx = Exchange(srv.port, "POST /api/sessions HTTP/1.1\r\n" + host +
                                                   "Content-Type: application/jsonx\r\nContent-Length: 2\r\nConnection: close\r\n\r\n{}");
  EXPECT_EQ(jsonx.substr(9, 3), "415") << jsonx.substr(0, 200);
  // A chunked body within the limit is read; a client that waits for "100 Continue" gets it once.
  const std::string body = json{{"participant", "chunky"}, {"split", "dev"}, {"index", 1}}.dump();
  char size[16];
  std::snprintf(size, sizeof size, "%zx", body.size());
  const int fd = SilentConnection(srv.port);
  timeval tv{5, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  const std::string head = "POST /api/sessions HTTP/1.1\r\n" + host +
                           "Content-Type: application/json\r\nExpect: 100-continue\r\nConnection: close\r\n"
                           "Transfer-Encoding: chunked\r\n\r\n";
  ::send(fd, head.data(), head.size(), MSG_NOSIGNAL);
  char buf[8192] = {};
  ssize_t n = ::recv(fd, buf, sizeof buf - 1, 0);
  ASSERT_GT(n, 0);
  EXPECT_EQ(std::string(buf, static_cast<size_t>(n)), "HTTP/1.1 100 Continue\r\n\r\n");
  const std::string chunked = std::string(size) + "\r\n" + body + "\r\n0\r\n\r\n";
  ::send(fd, chunked.data(), chunked.size(), MSG_NOSIGNAL);
  std::string answer;
  while ((n = ::recv(fd, buf, sizeof buf, 0)) > 0) answer.append(buf, static_cast<size_t>(n));
  ::close(fd);
  EXPECT_EQ(answer.rfind("HTTP/1.1 200 OK", 0), 0u) << answer.substr(0, 200);
  EXPECT_EQ(answer.find("100 Continue"), std::string::npos) << "a second 100 Continue";
  // Two requests in one write (pipelined) get two answers, in order.
  const std::string get = "GET /api/info HTTP/1.1\r\n" + host + "\r\n";
  const std::string two = Exchange(srv.port, get + "GET /nosuch HTTP/1.1\r\n" + host + "Connection: close\r\n\r\n");
  EXPECT_EQ(two.find("HTTP/1.1 200"), 0u) << two.substr(0, 200);
  EXPECT_NE(two.find("HTTP/1.1 404"), std::string::npos) << two.substr(0, 400);
}

// A page on another site (or one that rebinds its own name to this address) gets nothing: the
// Host must name this server, an Origin must be this server's, a body must be JSON.
TEST(ServeHttp, CrossSiteRequestsAreRefusedNamingTheCheck) {
  Running& srv = Shared();
  auto c = srv.Client();
  const auto evil_host = c.Get("/api/info", {{"Host", "evil.example"}});
  ASSERT_TRUE(evil_host);
  EXPECT_EQ(evil_host->status, 403);
  EXPECT_NE(evil_host->body.find("Host"), std::string::npos) << evil_host->body;
  EXPECT_NE(evil_host->body.find("--allow-host"), std::string::npos) << evil_host->body;
  const std::string start = json{{"participant", "x1"}, {"split", "dev"}, {"index", 2}}.dump();
  const auto evil_origin = c.Post("/api/sessions", {{"Origin", "http://evil.example"}}, start, "application/json");
  ASSERT_TRUE(evil_origin);
  EXPECT_EQ(evil_origin->status, 403);
  EXPECT_NE(evil_origin->body.find("cross-site"), std::string::npos) << evil_origin->body;
  const auto null_origin = c.Post("/api/sessions", {{"Origin", "null"}}, start, "application/json");
  EXPECT_EQ(null_origin->status, 403);
  const auto fetch_site = c.Post("/api/sessions", {{"Sec-Fetch-Site", "cross-site"}, {"Sec-Fetch-Mode", "cors"}}, start, "application/json");
  EXPECT_EQ(fetch_site->status, 403);
  const auto plain = c.Post("/api/sessions", start, "text/plain");
  ASSERT_TRUE(plain);
  EXPECT_EQ(plain->status, 415);
  EXPECT_NE(plain->body.find("application/json"), std::string::npos) << plain->body;
  // The server's own page: its Origin is the Host it was loaded from.
  const std::string self = "http://127.0.0.1:" + std::to_string(srv.port);
  const auto own = c.Post("/api/sessions", {{"Origin", self}, {"Sec-Fetch-Site", "same-origin"}}, start, "application/json");
  ASSERT_TRUE(own);
  EXPECT_EQ(own->status, 200) << own->body;
  // A link followed from another site (navigation) still opens the page.
  EXPECT_EQ(c.Get("/", {{"Sec-Fetch-Site", "cross-site"}, {"Sec-Fetch-Mode", "navigate"}})->status, 200);
}

TEST(ServeHttp, AReverseProxysHostIsAllowedWithAllowHost) {
  ServeOptions o;
  o.allow_hosts = {"study.example.org"};
  Running srv(o);
  auto c = srv.Client();
  EXPECT_EQ(c.Get("/api/info", {{"Host", "study.example.org"}})->status, 200);
  EXPECT_EQ(c.Get("/api/info", {{"Host", "study.example.org:8443"}})->status, 200);
  EXPECT_EQ(c.Post("/api/sessions", {{"Host", "study.example.org"}, {"Origin", "https://study.example.org"}},
                   json{{"participant", "px"}, {"split", "dev"}, {"index", 1}}.dump(), "application/json")->status, 200);
  EXPECT_EQ(c.Get("/api/info", {{"Host", "other.example.org"}})->status, 403);
  EXPECT_EQ(c.Get("/api/info")->status, 403);  // (only the listed names)
  ServeOptions bad;
  bad.allow_hosts = {"evil.example/x"};
  EXPECT_THROW(Running{bad}, std::invalid_argument);
}

// A session is acted on only with the key its start returned: its id, listed on the sessions
// page, is not enough; ids and keys come from the OS's random source.
TEST(ServeHttp, ASessionNeedsItsKeyAndTheListHoldsNoKey) {
  Running& srv = Shared();
  auto c = srv.Client();
  const auto r = c.Post("/api/sessions", json{{"participant", "k1"}, {"split", "dev"}, {"index", 4}}.dump(), "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200);
  const json s = json::parse(r->body);
  const std::string id = s["session"], key = s["key"];
  EXPECT_EQ(key.size(), 32u);
  EXPECT_EQ(id.size(), 32u);  // 20261225-150000-0123456789abcdef
  const std::string go = "/api/sessions/" + id + "/go";
  const auto none = c.Post(go.c_str(), "{}", "application/json");
  EXPECT_EQ(none->status, 403);
  EXPECT_NE(none->body.find("X-Session-Key"), std::string::npos);
  const auto wrong = c.Post(go.c_str(), {{"X-Session-Key", std::string(32, '0')}}, "{}", "application/json");
  EXPECT_EQ(wrong->status, 403);
  EXPECT_EQ(c.Get(("/api/sessions/" + id).c_str())->status, 403);
  EXPECT_EQ(c.Get(("/api/sessions/" + id).c_str(), {{"X-Session-Key", key}})->status, 200);
  const std::string list = c.Get("/api/sessions")->body;
  EXPECT_NE(list.find(id), std::string::npos);
  EXPECT_EQ(list.find(key), std::string::npos) << "the list gives a session's key away";
}

// Two servers sharing one sessions folder never give two sessions one id: each has its own log.
TEST(ServeHttp, TwoServersSharingASessionsFolderKeepTheirSessionsApart) {
  const fs::path shared = Fresh("two_servers");
  ServeOptions o;
  o.sessions = shared.string();
  Running a(o), b(o);
  auto ca = a.Client(), cb = b.Client();
  std::vector<std::string> ids;
  for (int i = 0; i < 3; ++i) {
    ids.push_back(Post(ca, "/api/sessions", {{"participant", "same"}, {"split", "dev"}, {"index", 1}})["session"]);
    ids.push_back(Post(cb, "/api/sessions", {{"participant", "same"}, {"split", "dev"}, {"index", 1}})["session"]);
  }
  EXPECT_EQ(std::set<std::string>(ids.begin(), ids.end()).size(), ids.size());
  for (const std::string& id : ids) {
    const auto lines = ReadLog(shared / "same" / (id + ".jsonl"));
    ASSERT_EQ(lines.size(), 1u) << id;
    EXPECT_EQ(lines[0]["seq"], 0);
  }
  // (And a second server cannot take the first one's port.)
  ServeOptions same_port = o;
  same_port.models = Models().string();
  same_port.allow_unfinished = true;
  same_port.data = testing::DataDir().string();
  same_port.port = a.port;
  Server third(same_port);
  EXPECT_THROW(third.Bind(), std::runtime_error);
}

// A participant folder planted as a symlink is refused, and nothing is written where it points.
TEST(ServeHttp, APlantedSymlinkInTheSessionsFolderIsNeverWrittenThrough) {
  const fs::path sessions = Fresh("planted"), elsewhere = Fresh("planted_elsewhere");
  fs::create_directory_symlink(elsewhere, sessions / "victim");
  ServeOptions o;
  o.sessions = sessions.string();
  Running srv(o);
  auto c = srv.Client();
  const auto r = c.Post("/api/sessions", json{{"participant", "victim"}, {"split", "dev"}, {"index", 1}}.dump(), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 500);
  EXPECT_NE(r->body.find("symbolic link"), std::string::npos) << r->body;
  EXPECT_TRUE(fs::is_empty(elsewhere));
  EXPECT_EQ(Parse(c.Get("/api/info"))["live_sessions"], 0);
}

// The token link's redirect stays on this server.
TEST(ServeHttp, TheTokenLinkNeverRedirectsElsewhere) {
  ServeOptions o;
  o.token = "t0ken-abc.123_~";
  Running srv(o);
  auto c = srv.Client();
  for (const std::string path : {"//evil.example/", "///evil.example/x", "/\\evil.example/", "/%2f%2fevil.example/"}) {
    const auto r = c.Get((path + "?token=" + o.token).c_str());
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, 303) << path;
    const std::string to = r->get_header_value("Location");
    EXPECT_EQ(to.rfind("/", 0), 0u) << to;
    EXPECT_NE(to.rfind("//", 0), 0u) << path << " -> " << to;
    EXPECT_EQ(to.find('\\'), std::string::npos) << to;
  }
  for (const std::string bad : {"with#hash1", "plus+sign1", "amp&ersand", "per%cent12", "spa ce1234"}) {
    ServeOptions b = o;
    b.token = bad;
    b.models = Models().string();
    b.data = testing::DataDir().string();
    EXPECT_THROW(Server s(b), std::invalid_argument) << bad;
  }
}

// A step whose images cannot be written (a full disk, here a file-size limit) is still recorded
// with what went wrong; a step whose line cannot be written ends the session, so no later step
// acts on a state its log does not hold.
TEST(ServeHttp, AStepIsNeverAppliedWithoutItsLine) {
  ServeOptions o;
  Running srv(o);
  auto c = srv.Client();
  const std::string id = StartSession(c, "full", 7);
  const fs::path log = fs::path(srv.options.sessions) / "full" / (id + ".jsonl");
  const auto ignore = std::signal(SIGXFSZ, SIG_IGN);
  rlimit old{};
  ::getrlimit(RLIMIT_FSIZE, &old);
  rlimit small = old;
  small.rlim_cur = fs::file_size(log) + 12000;  // room for a line or two; no room for an image
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  const json ins = Post(c, "/api/sessions/" + id + "/instruction", {{"corpus", true}});
  EXPECT_TRUE(ins.contains("images_error")) << ins.dump().substr(0, 300);
  small.rlim_cur = fs::file_size(log);  // no room for another line
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  const json adv = Post(c, "/api/sessions/" + id + "/advice", {{"text", "the target is in the upper left"}}, 500);
  ::setrlimit(RLIMIT_FSIZE, &old);
  std::signal(SIGXFSZ, ignore);
  EXPECT_NE(adv.value("error", "").find("has ended"), std::string::npos) << adv.dump();
  Post(c, "/api/sessions/" + id + "/go", json::object(), 404);  // the advised state is never executed
  const auto lines = ReadLog(log);
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[1]["event"], "instruction");
  EXPECT_TRUE(lines[1].contains("images_error"));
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
          const auto r = KeyedPost(c, path, body.dump());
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
// `blocks serve` started in the background on a free port: returns the port (0 when it did not start).
int StartProgram(const fs::path& sessions, const fs::path& out, int* pid) {
  const std::string cmd = std::string(BLOCKS_BINARY) + " serve --allow-unfinished --port 0 --models " + Models().string() + " --sessions " +
                          sessions.string() + " --data " + testing::DataDir().string() + " > " + out.string() + " 2>&1 & echo $!";
  FILE* p = popen(cmd.c_str(), "r");
  if (fscanf(p, "%d", pid) != 1) *pid = 0;
  pclose(p);
  int port = 0;
  for (int i = 0; i < 3000 && port == 0 && *pid > 0 && kill(*pid, 0) == 0; ++i) {
    std::ifstream in(out);
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const size_t at = text.find("http://127.0.0.1:");
    if (at != std::string::npos) port = std::atoi(text.c_str() + at + 17);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return port;
}

// A closed terminal (SIGHUP) stops it as SIGTERM does: each live session gets its last line.
TEST(ServeProgram, SighupStopsItWithEveryLineOnDisk) {
  const fs::path sessions = Fresh("sighup"), out = Fresh("sighup_out") / "stdout.txt";
  int pid = 0;
  const int port = StartProgram(sessions, out, &pid);
  ASSERT_GT(port, 0) << "the server did not start";
  httplib::Client c("127.0.0.1", port);
  c.set_read_timeout(120);
  const std::string a = StartSession(c, "h1");
  ASSERT_EQ(kill(pid, SIGHUP), 0);
  testing::WaitGone(pid);
  const auto lines = ReadLog(sessions / "h1" / (a + ".jsonl"));
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines.back()["reason"], "server stopped");
}

TEST(ServeProgram, SigtermStopsItWithEveryLineOnDisk) {
  const fs::path sessions = Fresh("sigterm"), out = Fresh("sigterm_out") / "stdout.txt";
  int pid = 0;
  const int port = StartProgram(sessions, out, &pid);
  ASSERT_GT(port, 0) << "the server did not start";
  httplib::Client c("127.0.0.1", port);
  c.set_read_timeout(120);
  const std::string a = StartSession(c, "t1"), b = StartSession(c, "t2");
  Post(c, "/api/sessions/" + a + "/instruction", {{"corpus", true}});
  Post(c, "/api/sessions/" + a + "/go", json::object());
  Post(c, "/api/sessions/" + b + "/instruction", {{"text", "Move the red block left."}});
  // A slow client mid-request, and one idle between requests: neither holds the server up.
  const int slow = SilentConnection(port), idle = SilentConnection(port);
  const std::string part = "POST /api/sessions HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) + "\r\nX-Slow: 1\r\n";
  ::send(slow, part.data(), part.size(), MSG_NOSIGNAL);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const auto t = std::chrono::steady_clock::now();
  ASSERT_EQ(kill(pid, SIGTERM), 0);
  // The server's stop is done when it says so (every session's line on disk); what follows is the
  // process freeing its corpus and models, which takes what the machine gives it.
  auto stopped = [&] {
    std::ifstream in(out);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>()).find("stopped (SIGTERM)") !=
           std::string::npos;
  };
  while (!stopped() && kill(pid, 0) == 0 && SecondsSince(t) < testing::kWaitSeconds)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_LT(SecondsSince(t), 2.0) << "SIGTERM took this long to stop the server with a slow client connected";
  testing::WaitGone(pid);
  EXPECT_NE(kill(pid, 0), 0) << "still running after SIGTERM";
  ::close(slow);
  ::close(idle);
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
