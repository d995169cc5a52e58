// The grasp server (serve/): its parts in isolation (metrics text, admission, tokens, the
// request reader) and the whole service on a free loopback port, checked against the CLI run on
// the same files: the same grasps for the same seed, the CLI's very message for each bad input
// class, and the HTTP behaviour the docs promise (413, 503 with Retry-After, 401, graceful
// SIGTERM).
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include "core/error.hpp"
#include "core/json_io.hpp"
#include "data/synth.hpp"
#include "deploy/example.hpp"
#include "model/grasp_model.hpp"
#include "serve/admission.hpp"
#include "serve/metrics.hpp"
#include "serve/request.hpp"
#include "serve/server.hpp"
#include "support/errors.hpp"
#include "support/random_model.hpp"
#include "support/scratch.hpp"

// After Eigen: httplib.h brings <resolv.h>, whose `_res` macro breaks Eigen's headers.
#include <httplib.h>

extern char** environ;

namespace hgf {
namespace {

namespace sfs = std::filesystem;
using namespace std::chrono_literals;

std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

void spit(const std::string& path, const std::string& s) {
  std::ofstream(path, std::ios::binary) << s;
}

// ---- metrics ----------------------------------------------------------------------------

TEST(ServeMetrics, ExpositionCountsEveryObservationInItsCumulativeBuckets) {
  serve::Metrics m;
  for (double s : {0.003, 0.2, 0.2, 7.0}) m.observe("sampling", s);
  m.count_request("/v1/infer", 200);
  m.count_request("/v1/infer", 200);
  m.count_request("/v1/infer", 400);
  const auto text = m.render(3, 1);
  const auto has = [&](const std::string& line) {
    return text.find(line + "\n") != std::string::npos;
  };
  // Counted by hand: 0.003 <= 0.005; 0.2 twice <= 0.25; 7 <= 10.
  EXPECT_TRUE(has("hgf_stage_seconds_bucket{stage=\"sampling\",le=\"0.005\"} 1")) << text;
  EXPECT_TRUE(has("hgf_stage_seconds_bucket{stage=\"sampling\",le=\"0.1\"} 1"));
  EXPECT_TRUE(has("hgf_stage_seconds_bucket{stage=\"sampling\",le=\"0.25\"} 3"));
  EXPECT_TRUE(has("hgf_stage_seconds_bucket{stage=\"sampling\",le=\"5\"} 3"));
  EXPECT_TRUE(has("hgf_stage_seconds_bucket{stage=\"sampling\",le=\"10\"} 4"));
  EXPECT_TRUE(has("hgf_stage_seconds_bucket{stage=\"sampling\",le=\"+Inf\"} 4"));
  EXPECT_TRUE(has("hgf_stage_seconds_sum{stage=\"sampling\"} 7.403"));
  EXPECT_TRUE(has("hgf_stage_seconds_count{stage=\"sampling\"} 4"));
  EXPECT_TRUE(has("hgf_requests_total{endpoint=\"/v1/infer\",status=\"200\"} 2"));
  EXPECT_TRUE(has("hgf_requests_total{endpoint=\"/v1/infer\",status=\"400\"} 1"));
  EXPECT_TRUE(has("hgf_queue_depth 3"));
  EXPECT_TRUE(has("hgf_in_flight 1"));
  // Every sample line is "name{labels} value" or "name value" (the format's grammar).
  std::istringstream lines(text);
  for (std::string l; std::getline(lines, l);) {
    if (l.rfind("# HELP ", 0) == 0 || l.rfind("# TYPE ", 0) == 0) continue;
    const auto sp = l.rfind(' ');
    ASSERT_NE(sp, std::string::npos) << l;
    char* end = nullptr;
    const std::string v = l.substr(sp + 1);
    std::strtod(v.c_str(), &end);
    EXPECT_EQ(*end, '\0') << l;
  }
}

// ---- admission --------------------------------------------------------------------------

TEST(ServeAdmission, RefusesBeyondWorkersPlusQueueAndWaitersGiveUpAtTheirDeadline) {
  serve::Admission a(1, 1);
  serve::Admission::Refusal why{};
  const auto far = serve::Admission::Clock::now() + 10s;
  auto first = a.enter(far, why);
  ASSERT_TRUE(first.has_value());
  EXPECT_EQ(first->slot(), 0);
  EXPECT_EQ(a.in_flight(), 1);
  std::atomic<int> second_slot{-2};
  std::thread waiter([&] {
    serve::Admission::Refusal w{};
    auto t = a.enter(far, w);
    second_slot = t ? t->slot() : -1;
  });
  while (a.waiting() < 1) std::this_thread::sleep_for(1ms);
  // One computing, one waiting: a third is refused at once, not queued.
  const auto t0 = serve::Admission::Clock::now();
  EXPECT_FALSE(a.enter(far, why).has_value());
  EXPECT_EQ(why, serve::Admission::Refusal::QueueFull);
  EXPECT_LT(serve::Admission::Clock::now() - t0, 1s);
  first.reset();  // the worker is free: the waiter gets its slot
  waiter.join();
  EXPECT_EQ(second_slot, 0);
  EXPECT_EQ(a.in_flight(), 0);

  serve::Admission b(1, 4);
  auto hold = b.enter(far, why);
  const auto t1 = serve::Admission::Clock::now();
  EXPECT_FALSE(b.enter(t1 + 50ms, why).has_value());
  EXPECT_EQ(why, serve::Admission::Refusal::TimedOut);
  EXPECT_GE(serve::Admission::Clock::now() - t1, 50ms);
  b.stop();
  EXPECT_FALSE(b.enter(far, why).has_value());
  EXPECT_EQ(why, serve::Admission::Refusal::Stopping);
}

// ---- tokens -----------------------------------------------------------------------------

TEST(ServeToken, FileIsTrimmedAndCheckedAndComparisonIsExact) {
  EXPECT_TRUE(serve::constant_time_equal("s3cret", "s3cret"));
  EXPECT_FALSE(serve::constant_time_equal("s3cret", "s3creT"));
  EXPECT_FALSE(serve::constant_time_equal("s3cret", "s3cre"));
  EXPECT_FALSE(serve::constant_time_equal("", "x"));
  EXPECT_TRUE(serve::constant_time_equal("", ""));
  const auto dir = test::scratch_dir("serve", "token");
  spit(dir + "/t", "abc-123\n");
  EXPECT_EQ(serve::read_token_file(dir + "/t"), "abc-123");
  spit(dir + "/empty", " \n");
  EXPECT_NE(test::error_of([&] { serve::read_token_file(dir + "/empty"); }).find("is empty"),
            std::string::npos);
  spit(dir + "/space", "a b\n");
  EXPECT_NE(test::error_of([&] { serve::read_token_file(dir + "/space"); }).find("printable"),
            std::string::npos);
  EXPECT_NE(test::error_of([&] { serve::read_token_file(dir + "/none"); }).find("regular file"),
            std::string::npos);
}

// ---- request reading ----------------------------------------------------------------------

TEST(ServeRequest, TheFormIsStrictAndNamesThePartAtFault) {
  const auto dir = test::scratch_dir("serve", "form");
  const deploy::InferOptions defaults;
  const std::string png("\x89PNG\r\n\x1a\n....", 12);
  const auto err = [&](std::vector<serve::Part> parts, bool rec = false) {
    return test::error_of([&] { serve::read_infer_request(parts, defaults, rec, dir); });
  };
  const serve::Part rgb{"rgb", "a.png", "image/png", png};
  const serve::Part K{"intrinsics", "", "", "{}"};
  const serve::Part hands{"hands", "", "", "{}"};
  EXPECT_NE(err({rgb, K, hands, {"rgbb", "", "", ""}}).find("unknown form field 'rgbb'"),
            std::string::npos);
  EXPECT_NE(err({rgb, rgb, K, hands}).find("form field 'rgb' is given twice"), std::string::npos);
  EXPECT_NE(err({K, hands}).find("'rgb' (PNG or JPEG image) is required"), std::string::npos);
  EXPECT_NE(err({rgb, hands}).find("'intrinsics'"), std::string::npos);
  EXPECT_NE(err({rgb, K}).find("either the form field 'hands'"), std::string::npos);
  EXPECT_NE(err({rgb, K, {"boxes", "", "", "{}"}})
                .find("needs a server started with "
                      "--reconstructor"),
            std::string::npos);
  EXPECT_NE(err({{"rgb", "", "", "GIF89a"}, K, hands}).find("rgb: the part is not a PNG or JPEG"),
            std::string::npos);
  EXPECT_NE(err({rgb, K, hands, {"depth", "", "", "BM.."}}).find("depth: the part is neither"),
            std::string::npos);
  const auto opt = [&](const std::string& json) {
    return err({rgb, K, hands, {"options", "", "", json}});
  };
  EXPECT_NE(opt(R"({"grasps": 1.5})").find("options: field 'grasps' must be an integer, got 1.5"),
            std::string::npos);
  EXPECT_NE(opt(R"({"stepz": 3})").find("options: unknown field 'stepz'"), std::string::npos);
  EXPECT_NE(opt(R"({"steps": 0})").find("options: steps must be at least 1"), std::string::npos);
  EXPECT_NE(opt(R"({"cfg": 1e9})").find("cfg_weight must be finite and at most 100"),
            std::string::npos);
  EXPECT_NE(opt(R"({"solver": "rk5"})").find("options: field 'solver'"), std::string::npos);
  EXPECT_NE(opt(R"({"depth_unit": 5})").find("depth_unit must be in"), std::string::npos);
  EXPECT_NE(opt(R"({"hand_clearance": -0.01})")
                .find("options:hand_clearance: expected a value in [0, 0.1] m, got -0.01"),
            std::string::npos);
  EXPECT_NE(opt(R"({"hand_clearance": "1cm"})").find("field 'hand_clearance'"), std::string::npos);
  EXPECT_NE(opt(R"({"seed": -1})").find("field 'seed' must be a non-negative integer"),
            std::string::npos);
  EXPECT_NE(opt(R"({"icp_rigid_vertices": "wrist"})")
                .find("options: field 'icp_rigid_vertices': the rigid refinement's vertices are "
                      "'wrist'"),
            std::string::npos);
  EXPECT_NE(opt(R"({"icp_rigid_restart_deg": 200})")
                .find("options: icp_rigid_restart_deg must be in [0, 180] degrees, got 200"),
            std::string::npos);
  EXPECT_NE(opt(R"({"icp_rigid": false, "icp_rigid_vertices": "palm"})")
                .find("options: icp_rigid_vertices needs the rigid refinement"),
            std::string::npos);
  EXPECT_NE(opt(R"({"icp_rigid_restart_deg": 0, "icp_rigid_restart_axes": 7})")
                .find("options: icp_rigid_restart_axes needs restarts"),
            std::string::npos);
  EXPECT_NE(opt(R"({"icp_rigid_restart_axes": 5})")
                .find("options: icp_rigid_restart_axes must be 3, 7 or 13, got 5"),
            std::string::npos);
  EXPECT_NE(
      opt(R"({"icp_rigid_solver": "gauss"})")
          .find("options: field 'icp_rigid_solver': the rigid refinement's solver is 'gauss'"),
      std::string::npos);
  EXPECT_NE(opt(R"({"icp": false, "icp_rigid_solver": "trimmed"})")
                .find("options: icp_rigid_solver needs the rigid refinement"),
            std::string::npos);
  EXPECT_NE(opt(R"({"icp_rigid": "yes"})").find("field 'icp_rigid'"), std::string::npos);
  EXPECT_NE(opt(R"({"grasps": 8, "grasps": 9})").find("duplicate key 'grasps'"), std::string::npos);
  // The folder the parts are stored in never shows.
  EXPECT_EQ(serve::without_folder("/tmp/x/rgb.png: bad; also /tmp/x/hands.json", "/tmp/x"),
            "rgb.png: bad; also hands.json");
}

// ---- the service --------------------------------------------------------------------------

// A tiny random model (saved like a trained one) and the example frame's files, shared by the
// service tests.
struct Fixture {
  std::string dir, model, frame;
  Fixture() {
    dir = test::scratch_dir("serve", "service");
    model = dir + "/model";
    frame = dir + "/frame";
    model::save_model(test::random_tiny_model(), model);
    const data::SynthWorld world(data::SynthOptions{}, 7);
    data::FullFrame f;
    const auto s = world.generate(16, &f);
    deploy::write_example(frame, s, f, 0.04, false);
  }
};

const Fixture& fixture() {
  static const Fixture f;
  return f;
}

// A server on a free loopback port, running on its own thread until the object goes.
struct Running {
  std::unique_ptr<serve::GraspServer> server;
  std::thread thread;
  int port = 0;
  explicit Running(serve::ServeOptions o) {
    o.model = fixture().model;
    o.port = 0;
    server = std::make_unique<serve::GraspServer>(o);
    port = server->bind();
    thread = std::thread([this] { server->run(); });
  }
  ~Running() {
    server->stop();
    thread.join();
  }
  httplib::Client client() const {
    httplib::Client c("127.0.0.1", port);
    c.set_read_timeout(120, 0);
    return c;
  }
};

serve::ServeOptions options(int threads = 1) {
  serve::ServeOptions o;
  o.threads = threads;
  return o;
}

// The example frame as a form; `replace` swaps in other parts (by field name, "" content drops).
httplib::MultipartFormDataItems frame_form(
    const std::string& options_json,
    const std::vector<std::pair<std::string, std::string>>& replace = {}) {
  const auto& d = fixture().frame;
  httplib::MultipartFormDataItems items = {
      {"rgb", slurp(d + "/rgb.png"), "rgb.png", "image/png"},
      {"depth", slurp(d + "/depth.png"), "depth.png", "image/png"},
      {"intrinsics", slurp(d + "/intrinsics.json"), "intrinsics.json", "application/json"},
      {"hands", slurp(d + "/hands.json"), "hands.json", "application/json"},
      {"extrinsics", slurp(d + "/extrinsics.json"), "extrinsics.json", "application/json"}};
  if (!options_json.empty()) items.push_back({"options", options_json, "", "application/json"});
  for (const auto& [name, content] : replace) {
    items.erase(
        std::remove_if(items.begin(), items.end(), [&](const auto& i) { return i.name == name; }),
        items.end());
    if (!content.empty()) items.push_back({name, content, name, ""});
  }
  return items;
}

// Runs the CLI in `cwd` (so that its messages name files as the server names parts); returns
// its exit status and what it printed.
// Runs a shell command in `cwd`; returns its exit status and what it printed (stdout + stderr).
std::pair<int, std::string> run_in(const std::string& cwd, const std::string& command) {
  const std::string cmd = "cd '" + cwd + "' && " + command + " 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  std::string out;
  char buf[4096];
  for (size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
  const int status = ::pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

// The CLI in `cwd`, so that its messages name files as the server names parts.
std::pair<int, std::string> run_cli(const std::string& cwd, const std::string& args) {
  return run_in(cwd, "HGF_THREADS=1 '" + std::string(HGF_CLI_PATH) + "' " + args);
}

// Equal JSON up to float rounding, leaving out the wall-clock timings and the input paths.
void expect_same_json(const nlohmann::json& a, const nlohmann::json& b, const std::string& at) {
  if (a.is_number() && b.is_number()) {
    const double x = a.get<double>(), y = b.get<double>();
    EXPECT_LE(std::abs(x - y), 1e-6 * (1 + std::abs(x))) << at << ": " << x << " vs " << y;
    return;
  }
  ASSERT_EQ(a.type(), b.type()) << at;
  if (a.is_object()) {
    ASSERT_EQ(a.size(), b.size()) << at;
    for (const auto& [k, v] : a.items()) {
      if (k == "timing_ms") continue;
      ASSERT_TRUE(b.contains(k)) << at << "." << k;
      expect_same_json(v, b.at(k), at + "." + k);
    }
  } else if (a.is_array()) {
    ASSERT_EQ(a.size(), b.size()) << at;
    for (size_t i = 0; i < a.size(); ++i)
      expect_same_json(a[i], b[i], at + "[" + std::to_string(i) + "]");
  } else {
    EXPECT_EQ(a, b) << at;
  }
}

TEST(ServeService, AValidRequestReturnsTheGraspsTheCliWritesForTheSameSeed) {
  const auto& fx = fixture();
  Running srv(options(1));
  auto c = srv.client();
  // The rigid refinement's vertices (the palm's) and solver (trimmed) given explicitly, on both
  // sides.
  const auto res = c.Post("/v1/infer", frame_form(R"({"grasps": 12, "steps": 3, "seed": 5,
                                                      "icp_rigid_vertices": "palm",
                                                      "icp_rigid_solver": "trimmed"})"));
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(res->get_header_value("Content-Type"), "application/json");
  const auto reply = nlohmann::json::parse(res->body);

  const auto out = fx.dir + "/cli_out";
  const auto [rc, text] =
      run_cli(fx.frame, "infer --model '" + fx.model +
                            "' --rgb rgb.png --depth depth.png "
                            "--intrinsics intrinsics.json --hands hands.json --extrinsics "
                            "extrinsics.json --grasps 12 --steps 3 --seed 5 "
                            "--icp-rigid-vertices palm --icp-rigid-solver trimmed --out '" +
                            out + "'");
  ASSERT_EQ(rc, 0) << text;
  const auto cli = nlohmann::json::parse(slurp(out + "/grasps.json"));
  EXPECT_EQ(reply["schema"], "hograspflow.infer/1");
  ASSERT_EQ(reply["hands"].size(), 1u);
  ASSERT_EQ(reply["hands"][0]["generated"], 12);
  ASSERT_TRUE(reply["hands"][0]["icp"]["rigid"].is_object());
  EXPECT_EQ(reply["hands"][0]["icp"]["rigid"]["status"], cli["hands"][0]["icp"]["rigid"]["status"]);
  // The vertices option reached the registration: the palm's were the ones registered (the
  // solver's field echoes the option; that it changes the registration is test_icp's).
  EXPECT_EQ(reply["hands"][0]["icp"]["rigid"]["vertices"], "palm") << reply["hands"][0]["icp"];
  EXPECT_EQ(reply["hands"][0]["icp"]["rigid"]["solver"], "trimmed") << reply["hands"][0]["icp"];
  EXPECT_FALSE(reply["hands"][0]["icp"].contains("palm")) << "the palm alone has no second stage";
  // The whole document agrees, its "inputs" included (parts are named as the CLI's files).
  expect_same_json(cli, reply, "grasps.json");

  // The schema served is docs' file, and the metrics counted the request and its stages.
  const auto schema = c.Get("/v1/schema");
  ASSERT_TRUE(schema);
  EXPECT_EQ(nlohmann::json::parse(schema->body),
            nlohmann::json::parse(
                slurp(std::string(HGF_SOURCE_DIR) + "/docs/schemas/infer.schema.json")));
  const auto metrics = c.Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_NE(metrics->body.find("hgf_requests_total{endpoint=\"/v1/infer\",status=\"200\"} 1\n"),
            std::string::npos)
      << metrics->body;
  EXPECT_NE(metrics->body.find("hgf_stage_seconds_count{stage=\"sampling\"} 1\n"),
            std::string::npos);
  const auto model = c.Get("/v1/model");
  ASSERT_TRUE(model);
  const auto mj = nlohmann::json::parse(model->body);
  EXPECT_EQ(mj["config"]["dit"]["dim"], 32);
  EXPECT_EQ(mj["workers"], 1);
  // The ranking it ranks with (the model's ranking.json; this model has none: the defaults).
  EXPECT_EQ(mj["ranking"], eval::RankOptions{}.to_json());
  const auto health = c.Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
  const auto nowhere = c.Get("/v2/infer");
  ASSERT_TRUE(nowhere);
  EXPECT_EQ(nowhere->status, 404);
  EXPECT_NE(nlohmann::json::parse(nowhere->body)["error"].get<std::string>().find("POST /v1/infer"),
            std::string::npos);
}

TEST(ServeService, EachBadInputClassIsA400CarryingTheCliMessage) {
  const auto& fx = fixture();
  Running srv(options(1));
  auto c = srv.client();
  const auto K = read_json_file(fx.frame + "/intrinsics.json", "intrinsics");
  auto hands = read_json_file(fx.frame + "/hands.json", "hands");
  struct Case {
    std::string name, part, content, expect;
  };
  auto K_small = K;
  K_small["width"] = K["width"].get<int>() / 2;
  K_small["cx"] = K["cx"].get<double>() / 2;
  auto hands_typo = hands;
  hands_typo["focal_lenght"] = 1000;
  auto hands_mm = hands;
  for (auto& v : hands_mm["hands"][0]["cam_t"]) v = v.get<double>() * 1000;
  auto hands_none = hands;
  hands_none["hands"] = nlohmann::json::array();
  std::string bad_crc = slurp(fx.frame + "/rgb.png");
  bad_crc[40] = static_cast<char>(bad_crc[40] ^ 0x5a);
  const std::vector<Case> cases = {
      {"size mismatch", "intrinsics", K_small.dump(), "the image is"},
      {"unknown top-level field", "hands", hands_typo.dump(), "unknown field 'focal_lenght'"},
      {"wrong units", "hands", hands_mm.dump(), "millimetres given?"},
      {"empty content", "hands", hands_none.dump(), "lists no hands"},
      {"NaN in JSON", "hands", R"({"hands": [{"betas": [NaN]}]})", "NaN or Infinity"},
      {"duplicate key", "intrinsics", R"({"fx": 600, "fx": 900})", "duplicate key 'fx'"},
      {"corrupt image", "rgb", bad_crc, "CRC"},
      {"empty file", "hands", " ", "not valid JSON"},
  };
  const auto dir = fx.dir + "/bad";
  for (const auto& k : cases) {
    SCOPED_TRACE(k.name);
    const auto res = c.Post("/v1/infer", frame_form("", {{k.part, k.content}}));
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 400) << res->body;
    const auto msg = nlohmann::json::parse(res->body)["error"].get<std::string>();
    EXPECT_NE(msg.find(k.expect), std::string::npos) << msg;
    // The CLI on the same bytes, in files named as the parts are.
    sfs::remove_all(dir);
    sfs::create_directories(dir);
    for (const auto& f :
         {"rgb.png", "depth.png", "intrinsics.json", "hands.json", "extrinsics.json"})
      sfs::copy_file(fx.frame + "/" + f, dir + "/" + f);
    spit(dir + "/" + (k.part == "rgb" ? std::string("rgb.png") : k.part + ".json"), k.content);
    const auto [rc, text] =
        run_cli(dir, "infer --model '" + fx.model +
                         "' --rgb rgb.png --depth depth.png "
                         "--intrinsics intrinsics.json --hands hands.json --extrinsics "
                         "extrinsics.json --out out");
    EXPECT_EQ(rc, 1) << text;
    EXPECT_EQ(text, "error: " + msg + "\n");
  }
  // Not a form at all, and a query parameter it does not take.
  const auto raw = c.Post("/v1/infer", "{}", "application/json");
  ASSERT_TRUE(raw);
  EXPECT_EQ(raw->status, 400);
  EXPECT_NE(raw->body.find("multipart/form-data"), std::string::npos);
  const auto q = c.Post("/v1/infer?debug=1", frame_form(""));
  ASSERT_TRUE(q);
  EXPECT_EQ(q->status, 400);
  EXPECT_NE(q->body.find("unknown query parameter 'debug'"), std::string::npos) << q->body;
  // The server is still up and answers a good request after all of them.
  // Grasps whose ranking needs more memory than the budget: named as the option, not the flag.
  const auto rank = c.Post("/v1/infer", frame_form(R"({"grasps": 30000, "steps": 1})"));
  ASSERT_TRUE(rank);
  EXPECT_EQ(rank->status, 400);
  EXPECT_NE(rank->body.find("options: field 'grasps': ranking the pair distances of 30000 grasps"),
            std::string::npos)
      << rank->body;
  const auto ok = c.Post("/v1/infer", frame_form(R"({"grasps": 4, "steps": 2})"));
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200);
}

TEST(ServeService, ViewerOneAddsTheViewerPageToTheSameDocument) {
  auto o = options(1);
  o.three_dir = HGF_THREE_DIR;
  Running srv(o);
  auto c = srv.client();
  const auto res =
      c.Post("/v1/infer?viewer=1", frame_form(R"({"grasps": 6, "steps": 2, "seed": 3})"));
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body.substr(0, 500);
  auto doc = nlohmann::json::parse(res->body);
  ASSERT_TRUE(doc.contains("viewer_html"));
  const auto page = doc["viewer_html"].get<std::string>();
  EXPECT_NE(page.find("window.viewerState"), std::string::npos);
  EXPECT_NE(page.find("data:text/javascript;base64,"), std::string::npos);
  // Without the page, the same document as a plain request with the same seed.
  const auto plain = c.Post("/v1/infer", frame_form(R"({"grasps": 6, "steps": 2, "seed": 3})"));
  ASSERT_TRUE(plain);
  doc.erase("viewer_html");
  expect_same_json(nlohmann::json::parse(plain->body), doc, "reply");
  const auto bad = c.Post("/v1/infer?viewer=yes", frame_form(""));
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 400);
  EXPECT_NE(bad->body.find("'viewer' must be 0 or 1"), std::string::npos);
  // A server that has no three.js says so, and still answers without the page.
  Running bare(options(1));
  auto c2 = bare.client();
  const auto none = c2.Post("/v1/infer?viewer=1", frame_form(R"({"grasps": 4, "steps": 2})"));
  ASSERT_TRUE(none);
  EXPECT_EQ(none->status, 400);
  EXPECT_NE(none->body.find("without three.js"), std::string::npos) << none->body;
}

TEST(ServeService, OversizeBodiesAre413AndAFullQueueIs503WithRetryAfter) {
  // One worker, no queue, and a hook that holds the worker once it has admitted a request until
  // the test lets it go: the order of events does not depend on timing.
  std::mutex mu;
  std::condition_variable cv;
  bool admitted = false, release = false;
  auto o = options(1);
  o.max_body_bytes = 4 << 20;  // the example frame is ~0.5 MiB
  o.queue = 0;
  o.on_admitted = [&] {
    std::unique_lock<std::mutex> lock(mu);
    admitted = true;
    cv.notify_all();
    cv.wait(lock, [&] { return release; });
  };
  Running srv(o);
  auto c = srv.client();
  const auto big = c.Post("/v1/infer", frame_form("", {{"options", std::string(5 << 20, ' ')}}));
  ASSERT_TRUE(big);
  EXPECT_EQ(big->status, 413);
  EXPECT_NE(big->body.find("over the limit of 4194304 bytes"), std::string::npos) << big->body;
  // A body without a declared length (chunked) is refused before it is read. The server closes
  // the connection with the body unread, so the client sees either the 411 or, when the kernel's
  // reset overtakes the reply, a broken connection; never a 200, and the server stays up.
  const auto chunked = c.Post(
      "/v1/infer",
      [](size_t, httplib::DataSink& sink) {
        sink.write("abc", 3);
        sink.done();
        return true;
      },
      "multipart/form-data; boundary=x");
  if (chunked) EXPECT_EQ(chunked->status, 411) << chunked->body;
  const auto health = c.Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);

  std::atomic<int> first_status{0};
  std::thread first([&] {
    auto c2 = srv.client();
    const auto r = c2.Post("/v1/infer", frame_form(R"({"grasps": 4, "steps": 2})"));
    first_status = r ? r->status : -1;
  });
  {
    std::unique_lock<std::mutex> lock(mu);
    ASSERT_TRUE(cv.wait_for(lock, 60s, [&] { return admitted; }));
  }
  // The worker is held: the next request is refused at once, and /metrics still answers.
  const auto busy = c.Post("/v1/infer", frame_form(R"({"grasps": 4, "steps": 2})"));
  ASSERT_TRUE(busy);
  EXPECT_EQ(busy->status, 503) << busy->body;
  EXPECT_EQ(busy->get_header_value("Retry-After"), "1");
  EXPECT_NE(busy->body.find("server busy"), std::string::npos);
  const auto m = c.Get("/metrics");
  ASSERT_TRUE(m);
  EXPECT_NE(m->body.find("hgf_in_flight 1\n"), std::string::npos);
  {
    std::lock_guard<std::mutex> lock(mu);
    release = true;
  }
  cv.notify_all();
  first.join();
  EXPECT_EQ(first_status, 200);
}

TEST(ServeService, HostileRequestsGetWholeJsonRepliesAndTheServerStaysUp) {
  auto o = options(1);
  o.max_grasp_steps = 10000;
  Running srv(o);
  auto c = srv.client();
  // A path that is not UTF-8 once decoded, and one whose cut would split a character.
  for (const std::string& path : {std::string("/%FF%FE"), "/" + std::string(199, 'a') + "%C3%A9"}) {
    const auto r = c.Get(path.c_str());
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, 404);
    EXPECT_NO_THROW((void)nlohmann::json::parse(r->body)) << r->body;
  }
  // A part name that is not UTF-8.
  auto form = frame_form("");
  form.push_back({std::string("\xff\xfe"), "x", "", ""});
  const auto bad_name = c.Post("/v1/infer", form);
  ASSERT_TRUE(bad_name);
  EXPECT_EQ(bad_name->status, 400);
  EXPECT_NE(
      nlohmann::json::parse(bad_name->body)["error"].get<std::string>().find("unknown form field"),
      std::string::npos);
  // More sampling work than the server allows per hand.
  const auto work = c.Post("/v1/infer", frame_form(R"({"grasps": 1000, "steps": 20})"));
  ASSERT_TRUE(work);
  EXPECT_EQ(work->status, 400);
  EXPECT_NE(work->body.find("above this server's limit of 10000"), std::string::npos) << work->body;
  const auto ok = c.Post("/v1/infer", frame_form(R"({"grasps": 4, "steps": 2})"));
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200);
}

// The two example clients against a running server: tools/client.py saves the reply document
// (the one a direct request gets) and prints the best grasps; the C++ client prints them too, and
// both exit 1 with the server's message on an error reply.
TEST(ServeClients, ThePythonAndCppClientsGetTheDocumentAndReportErrors) {
  const auto& fx = fixture();
  Running srv(options(1));
  const std::string url = "127.0.0.1:" + std::to_string(srv.port);
  const std::string files =
      " --rgb rgb.png --depth depth.png --intrinsics intrinsics.json --hands hands.json"
      " --extrinsics extrinsics.json";
  const std::string opts = R"( --options '{"grasps": 6, "steps": 2, "seed": 4}')";
  const std::string client_py =
      "/usr/bin/python3 '" + std::string(HGF_SOURCE_DIR) + "/tools/client.py' --url http://" + url;
  const auto out = fx.dir + "/client_reply.json";
  const auto [rc_py, text_py] = run_in(fx.frame, client_py + files + opts + " --out '" + out + "'");
  ASSERT_EQ(rc_py, 0) << text_py;
  EXPECT_NE(text_py.find("hand 0 (right)"), std::string::npos) << text_py;
  auto c = srv.client();
  const auto direct = c.Post("/v1/infer", frame_form(R"({"grasps": 6, "steps": 2, "seed": 4})"));
  ASSERT_TRUE(direct);
  expect_same_json(nlohmann::json::parse(direct->body), nlohmann::json::parse(slurp(out)),
                   "client.py --out");
  const auto [rc_cpp, text_cpp] =
      run_in(fx.frame, "'" + std::string(HGF_GRASP_CLIENT_PATH) + "' --url " + url + files + opts);
  EXPECT_EQ(rc_cpp, 0) << text_cpp;
  EXPECT_NE(text_cpp.find("hand 0:"), std::string::npos) << text_cpp;
  EXPECT_NE(text_cpp.find("#0 score"), std::string::npos) << text_cpp;
  // An error reply: exit status 1 and the server's message, from both.
  const std::string bad = " --rgb rgb.png --intrinsics hands.json --hands hands.json";
  for (const auto& client :
       {client_py, "'" + std::string(HGF_GRASP_CLIENT_PATH) + "' --url " + url}) {
    const auto [rc_bad, text_bad] = run_in(fx.frame, client + bad);
    EXPECT_EQ(rc_bad, 1) << text_bad;
    EXPECT_NE(text_bad.find("HTTP 400: intrinsics.json: unknown field"), std::string::npos)
        << text_bad;
  }
}

// ---- raw HTTP: what a client library would never send ---------------------------------

// A TCP connection to the server that sends bytes as given.
class RawConnection {
 public:
  explicit RawConnection(int port) : fd_(::socket(AF_INET, SOCK_STREAM, 0)) {
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<uint16_t>(port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    timeval tv{0, 10000};  // reads wait at most 10 ms, so that a test can poll
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  }
  ~RawConnection() { ::close(fd_); }
  bool connected() const { return connected_; }
  bool send(const std::string& s) {
    return ::send(fd_, s.data(), s.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(s.size());
  }
  // Appends what arrives to received(); false once the server has closed the connection.
  bool poll() {
    char buf[4096];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    if (n > 0) received_.append(buf, static_cast<size_t>(n));
    return n != 0 && !(n < 0 && errno != EAGAIN && errno != EWOULDBLOCK);
  }
  // Everything until the server closes (at most `limit`); false if it is still open then.
  bool read_to_end(std::chrono::duration<double> limit) {
    const auto end = std::chrono::steady_clock::now() + limit;
    while (std::chrono::steady_clock::now() < end)
      if (!poll()) return true;
    return false;
  }
  const std::string& received() const { return received_; }

 private:
  int fd_;
  bool connected_ = false;
  std::string received_;
};

size_t count_of(const std::string& s, const std::string& what) {
  size_t n = 0;
  for (size_t at = s.find(what); at != std::string::npos; at = s.find(what, at + 1)) ++n;
  return n;
}

// Requests no HTTP client library would send, each answered at once with one whole reply and
// the connection closed: lengths that are not byte counts (the library would read or skip
// 2^64 - 1 bytes for "-1"), boundaries it cannot use, a body that does not match its boundary,
// a header line over the library's limit (once answered twice: the rest was read as a second
// request), and query parameters a route does not take.
TEST(ServeService, MalformedRequestsGetOneReplyNamingWhatIsWrong) {
  Running srv(options(1));
  const auto& d = fixture().frame;
  const std::string part =
      "--B\r\nContent-Disposition: form-data; name=\"rgb\"; filename=\"rgb.png\"\r\n\r\n" +
      slurp(d + "/rgb.png") + "\r\n";
  struct Case {
    std::string name, head, body;
    int status;
    std::string message;
  };
  const auto post = [](const std::string& length, const std::string& type,
                       const std::string& extra = "") {
    return "POST /v1/infer HTTP/1.1\r\nHost: x\r\nContent-Type: " + type +
           "\r\nContent-Length: " + length + "\r\n" + extra + "\r\n";
  };
  const std::string mp = "multipart/form-data; boundary=B";
  const std::vector<Case> cases = {
      {"length -1", post("-1", mp), "xxxx", 400, "Content-Length '-1' is not a byte count"},
      {"length 2^64", post("18446744073709551616", mp), "xxxx", 400, "is not a byte count"},
      {"length with letters", post("12abc", mp), "xxxx", 400, "'12abc' is not a byte count"},
      {"length 10 GB", post("10000000000", mp), "xxxx", 413,
       "request body of 10000000000 bytes is over the limit of 67108864 bytes"},
      {"two lengths", post("4", mp, "Content-Length: 5\r\n"), "xxxx", 400,
       "more than one Content-Length header"},
      {"no boundary", post(std::to_string(part.size() + 7), "multipart/form-data"),
       part + "--B--\r\n", 400, "multipart/form-data without a boundary parameter"},
      {"boundary of 71 characters",
       post(std::to_string(part.size() + 7),
            "multipart/form-data; boundary=" + std::string(71, 'b')),
       part + "--B--\r\n", 400, "the multipart boundary must be 1 to 70 characters"},
      {"body with another boundary",
       post(std::to_string(part.size() + 7), "multipart/form-data; boundary=C"), part + "--B--\r\n",
       400, "does not parse with the boundary its Content-Type names"},
      {"body without its closing line", post(std::to_string(part.size()), mp), part, 400,
       "does not parse with the boundary"},
      {"header line of 100 KB",
       "POST /v1/infer HTTP/1.1\r\nContent-Type: multipart/form-data; boundary=" +
           std::string(100000, 'b') + "\r\nContent-Length: 4\r\n\r\n",
       "xxxx", 400, "malformed HTTP request"},
      {"query parameter on GET", "GET /v1/model?foo=1 HTTP/1.1\r\nHost: x\r\n\r\n", "", 400,
       "unknown query parameter 'foo' (GET /v1/model takes none)"},
  };
  for (const auto& c : cases) {
    RawConnection conn(srv.port);
    ASSERT_TRUE(conn.connected());
    conn.send(c.head);
    conn.send(c.body);  // may fail once the server has answered and closed: that is allowed
    ASSERT_TRUE(conn.read_to_end(15s)) << c.name << ": the connection is still open";
    const auto& r = conn.received();
    EXPECT_EQ(r.rfind("HTTP/1.1 " + std::to_string(c.status) + " ", 0), 0u) << c.name << "\n" << r;
    EXPECT_EQ(count_of(r, "HTTP/1.1 "), 1u) << c.name << "\n" << r.substr(0, 2000);
    EXPECT_NE(r.find(c.message), std::string::npos) << c.name << "\n" << r.substr(0, 2000);
    const auto body_at = r.find("\r\n\r\n");
    ASSERT_NE(body_at, std::string::npos) << c.name;
    EXPECT_NO_THROW((void)nlohmann::json::parse(r.substr(body_at + 4))) << c.name;
  }
  auto client = srv.client();
  const auto health = client.Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
}

// Slow senders (slowloris): more connections than the server has threads, each sending its
// headers (or its body) one byte at a time. Each is closed at its deadline (--read-timeout for
// the headers; that plus its length at 256 KiB/s for a body), and /healthz is answered while
// they are open.
TEST(ServeService, SlowSendersAreCutOffAtTheirDeadlineAndTheServerStaysUp) {
  auto o = options(1);
  o.read_timeout_s = 1;
  o.queue = 1;
  o.connections = 2;  // 1 worker + 1 queued + 2: four threads for ten slow connections
  Running srv(o);
  std::vector<std::unique_ptr<RawConnection>> slow;
  std::vector<std::chrono::steady_clock::time_point> opened;
  for (int i = 0; i < 10; ++i) {
    slow.push_back(std::make_unique<RawConnection>(srv.port));
    opened.push_back(std::chrono::steady_clock::now());
    ASSERT_TRUE(slow.back()->connected());
    slow.back()->send(i % 2 ? "GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: "
                            : "POST /v1/infer HTTP/1.1\r\nHost: x\r\nContent-Type: "
                              "multipart/form-data; boundary=B\r\nContent-Length: 1000\r\n\r\n"
                              "--B\r\nContent-Disposition: form-data; name=\"options\"\r\n\r\n");
  }
  const auto t0 = std::chrono::steady_clock::now();
  std::atomic<int> health_status{0};
  std::atomic<double> health_s{-1};
  std::thread health([&] {
    auto c = srv.client();
    const auto r = c.Get("/healthz");
    health_status = r ? r->status : -1;
    health_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  });
  // A byte to each connection every ~0.1 s (ten polls of 10 ms): far within the per-read
  // timeout (read timeout + 5 s), so only the deadline can end them.
  std::vector<double> open_for(slow.size(), -1);
  while (std::chrono::steady_clock::now() - t0 < 20s) {
    bool open = false;
    for (size_t i = 0; i < slow.size(); ++i) {
      if (open_for[i] >= 0) continue;
      slow[i]->send("a");
      if (slow[i]->poll())
        open = true;
      else
        open_for[i] =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - opened[i]).count();
    }
    if (!open) break;
  }
  health.join();
  EXPECT_EQ(health_status, 200);
  // Four threads, ten slow connections: /healthz waits for two rounds of them to be cut.
  EXPECT_LT(health_s.load(), 6.0);
  for (size_t i = 0; i < slow.size(); ++i) {
    // Headers: 1 s; the body of 1000 bytes: 1 s + 4 ms; from when a thread reads them (six wait
    // for one), checked every 0.1 s. Cut, not answered: the library never saw a whole request.
    EXPECT_GE(open_for[i], 0.9) << "connection " << i;
    EXPECT_LT(open_for[i], 8.0) << "connection " << i;
    EXPECT_EQ(slow[i]->received().find("HTTP/1.1 "), std::string::npos)
        << "connection " << i << ": " << slow[i]->received();
  }
  // A request sent at a normal pace is still answered.
  auto c = srv.client();
  const auto ok = c.Post("/v1/infer", frame_form(R"({"grasps": 4, "steps": 2})"));
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200) << ok->body;
}

TEST(ServeService, TheTokenIsRequiredEverywhereButHealthz) {
  auto o = options(1);
  o.token = "let-me-in";
  Running srv(o);
  auto c = srv.client();
  const auto none = c.Get("/v1/model");
  ASSERT_TRUE(none);
  EXPECT_EQ(none->status, 401);
  EXPECT_EQ(none->get_header_value("WWW-Authenticate"), "Bearer");
  const auto wrong = c.Get("/metrics", {{"Authorization", "Bearer let-me-iN"}});
  ASSERT_TRUE(wrong);
  EXPECT_EQ(wrong->status, 401);
  const auto infer = c.Post("/v1/infer", frame_form(""));
  ASSERT_TRUE(infer);
  EXPECT_EQ(infer->status, 401);
  const auto right = c.Get("/v1/model", {{"Authorization", "Bearer let-me-in"}});
  ASSERT_TRUE(right);
  EXPECT_EQ(right->status, 200);
  EXPECT_EQ(nlohmann::json::parse(right->body)["token_required"], true);
  const auto health = c.Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
}

TEST(ServeService, SigtermLetsTheRequestInFlightFinishAndExitsZero) {
  const auto& fx = fixture();
  const auto ready = fx.dir + "/ready";
  sfs::remove(ready);
  const std::string cli = HGF_CLI_PATH;
  // 3000 grasps x 300 steps: a request that computes for seconds, above the default work limit.
  std::vector<std::string> args = {cli,
                                   "serve",
                                   "--model",
                                   fx.model,
                                   "--port",
                                   "0",
                                   "--threads",
                                   "1",
                                   "--ready-file",
                                   ready,
                                   "--max-grasp-steps",
                                   "1000000"};
  std::vector<char*> argv;
  for (auto& s : args) argv.push_back(s.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  ASSERT_EQ(::posix_spawn(&pid, cli.c_str(), nullptr, nullptr, argv.data(), environ), 0);
  for (int i = 0; i < 6000 && !sfs::exists(ready); ++i) std::this_thread::sleep_for(10ms);
  ASSERT_TRUE(sfs::exists(ready)) << "the server did not start";
  const int port = std::stoi(slurp(ready));
  httplib::Client c("127.0.0.1", port);
  c.set_read_timeout(120, 0);
  std::atomic<int> status{0};
  std::atomic<size_t> grasps{0};
  std::atomic<int64_t> replied_at{0};
  std::string body;
  std::thread request([&] {
    httplib::Client c2("127.0.0.1", port);
    c2.set_read_timeout(120, 0);
    const auto r = c2.Post("/v1/infer", frame_form(R"({"grasps": 3000, "steps": 300})"));
    replied_at = std::chrono::steady_clock::now().time_since_epoch().count();
    status = r ? r->status : -1;
    if (r) body = r->body.substr(0, 1000);
    if (r && r->status == 200) grasps = nlohmann::json::parse(r->body)["hands"][0]["generated"];
  });
  bool in_flight = false;
  for (int i = 0; i < 3000 && !in_flight; ++i) {
    const auto m = c.Get("/metrics");
    in_flight = m && m->body.find("hgf_in_flight 1\n") != std::string::npos;
    if (!in_flight) std::this_thread::sleep_for(5ms);
  }
  ASSERT_TRUE(in_flight);
  const int64_t signalled_at = std::chrono::steady_clock::now().time_since_epoch().count();
  ASSERT_EQ(::kill(pid, SIGTERM), 0);
  request.join();
  // The request was still computing when the signal came, and got its whole reply.
  EXPECT_GT(replied_at.load(), signalled_at);
  EXPECT_EQ(status, 200) << body;
  EXPECT_EQ(grasps, 3000u);
  int wstatus = 0;
  ASSERT_EQ(::waitpid(pid, &wstatus, 0), pid);
  ASSERT_TRUE(WIFEXITED(wstatus));
  EXPECT_EQ(WEXITSTATUS(wstatus), 0);
  // Nothing listens any more.
  httplib::Client after("127.0.0.1", port);
  after.set_connection_timeout(1, 0);
  EXPECT_FALSE(after.Get("/healthz"));
}

}  // namespace
}  // namespace hgf
