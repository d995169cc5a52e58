#include "serve/server.hpp"

#include <ATen/Parallel.h>
#include <stdlib.h>
#include <torch/torch.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>

#include "core/error.hpp"
#include "core/limits.hpp"
#include "core/message.hpp"
#include "core/runtime.hpp"
#include "deploy/infer.hpp"
#include "deploy/reconstructor.hpp"
#include "deploy/viewer.hpp"
#include "hand/hand_model.hpp"
#include "hand/mano.hpp"
#include "model/grasp_model.hpp"
#include "serve/admission.hpp"
#include "serve/connections.hpp"
#include "serve/metrics.hpp"
#include "serve/request.hpp"
#include "serve/schema.hpp"

// Last: httplib.h brings <resolv.h>, whose `_res` macro breaks Eigen's headers.
#include <httplib.h>

namespace hgf::serve {

namespace sfs = std::filesystem;
using Clock = std::chrono::steady_clock;

void ServeOptions::validate() const {
  check(!model.empty(), "serve", "--model is required");
  check(port >= 0 && port <= 65535, "serve --port",
        "must be in 0..65535, got " + std::to_string(port));
  check(workers >= 1 && workers <= 64, "serve --workers",
        "must be in 1..64, got " + std::to_string(workers));
  check(queue >= 0 && queue <= 1024, "serve --queue",
        "must be in 0..1024, got " + std::to_string(queue));
  check(threads >= 1 && static_cast<int64_t>(threads) * workers <= limits::kMaxThreads,
        "serve --threads",
        "workers x threads must be in 1.." + std::to_string(limits::kMaxThreads) + ", got " +
            std::to_string(workers) + " x " + std::to_string(threads));
  check(max_body_bytes >= 1024 && max_body_bytes <= (std::size_t{1} << 30), "serve --max-body-mb",
        "the request size limit must be between 1 KiB and 1 GiB");
  check(max_grasp_steps >= 1, "serve --max-grasp-steps",
        "must be at least 1, got " + std::to_string(max_grasp_steps));
  check(timeout_s > 0 && timeout_s <= 3600, "serve --timeout",
        "must be in (0, 3600] seconds, got " + format_number(timeout_s));
  check(read_timeout_s > 0 && read_timeout_s <= 3600, "serve --read-timeout",
        "must be in (0, 3600] seconds, got " + format_number(read_timeout_s));
  check(connections >= 1 && connections <= 1024, "serve --connections",
        "must be in 1..1024, got " + std::to_string(connections));
  infer.sampler.validate("serve: sampler options");
}

std::string read_token_file(const std::string& path) {
  std::error_code ec;
  const auto st = sfs::status(path, ec);
  check(!ec && sfs::is_regular_file(st), path, "the token file is not a readable regular file");
  check(sfs::file_size(path, ec) <= 4096 && !ec, path, "the token file is over 4 KiB");
  std::ifstream f(path, std::ios::binary);
  std::string t((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  check(static_cast<bool>(f) || f.eof(), path, "cannot read the token file");
  while (!t.empty() &&
         (t.back() == '\n' || t.back() == '\r' || t.back() == ' ' || t.back() == '\t'))
    t.pop_back();
  check(!t.empty(), path, "the token file is empty");
  for (unsigned char c : t)
    check(c > 0x20 && c < 0x7f, path,
          "the token must be printable ASCII without spaces (as an HTTP header carries it)");
  return t;
}

bool constant_time_equal(const std::string& a, const std::string& b) {
  // Every byte of the longer string is visited whatever the content; only the lengths (which a
  // timing attacker may learn anyway) change the time.
  const size_t n = std::max(a.size(), b.size());
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (size_t i = 0; i < n; ++i) {
    const unsigned char x = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
    const unsigned char y = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
    diff |= static_cast<unsigned char>(x ^ y);
  }
  return diff == 0;
}

namespace {

// A private, empty folder for one request's parts (mkdtemp: mode 0700), removed with them.
class Scratch {
 public:
  Scratch() {
    auto tmpl = (sfs::temp_directory_path() / "hgf-serve-XXXXXX").string();
    check(::mkdtemp(tmpl.data()) != nullptr, "serve",
          "cannot create a scratch folder under " + sfs::temp_directory_path().string());
    path_ = tmpl;
  }
  ~Scratch() {
    std::error_code ec;
    sfs::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// Every reply's JSON text. Messages may quote request bytes (a part name, a path) that are not
// UTF-8, which nlohmann's dump would throw on: they are replaced by U+FFFD instead.
std::string json_text(const nlohmann::json& j) {
  return j.dump(1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
}

void json_reply(httplib::Response& res, int status, const nlohmann::json& j) {
  res.status = status;
  res.set_content(json_text(j), "application/json");
}

void error_reply(httplib::Response& res, int status, const std::string& message) {
  json_reply(res, status, {{"error", message}, {"status", status}});
}

// Requests beyond the deadline of the one they belong to.
struct Timeout : Error {
  using Error::Error;
};

const char* const kRoutes =
    "POST /v1/infer, GET /v1/schema, GET /v1/model, GET /healthz, GET /metrics";

// A declared length above the limit by more than this is refused before a byte of the body is
// read (the connection is closed unread); below it, the library reads and drops the body first,
// so that a client still sending it gets the 413 rather than a broken connection.
constexpr uint64_t kMaxBodyDrainBytes = uint64_t{64} << 20;

// Set by the pre-routing handler on a request whose Content-Type it refuses (see there).
const char* const kRefusedHeader = "X-Hgf-Refused";

std::string peer_of(const httplib::Request& req) {
  return ConnectionDeadlines::peer_key(req.remote_addr, req.remote_port);
}

bool all_digits(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

// What is wrong with a multipart/form-data Content-Type, or "" if nothing: RFC 2046 allows a
// boundary of 1 to 70 characters of a small set, and the library takes everything after
// "boundary=" as the boundary, so it must also be the last parameter.
std::string boundary_problem(const std::string& content_type) {
  const auto at = content_type.find("boundary=");
  if (at == std::string::npos)
    return "Content-Type: multipart/form-data without a boundary parameter (expected "
           "'multipart/form-data; boundary=...')";
  std::string b = content_type.substr(at + 9);
  if (b.size() >= 2 && b.front() == '"' && b.back() == '"') b = b.substr(1, b.size() - 2);
  const auto allowed = [](char c) {
    return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
           std::string_view("'()+_,-./:=? ").find(c) != std::string_view::npos;
  };
  if (b.empty() || b.size() > 70 || !std::all_of(b.begin(), b.end(), allowed) || b.back() == ' ')
    return "Content-Type: the multipart boundary must be 1 to 70 characters of those RFC 2046 "
           "allows (letters, digits, '()+_,-./:=? and inner spaces) and the last parameter; got "
           "'" +
           b.substr(0, 80) +
           (b.size() > 80 ? "...' (" + std::to_string(b.size()) + " bytes)" : "'");
  return "";
}

}  // namespace

struct GraspServer::Impl {
  ServeOptions o;
  std::vector<model::GraspModel> models;                   // one per worker slot
  std::vector<std::optional<deploy::Reconstructor>> recs;  // one per worker slot, if any
  std::unique_ptr<hand::HandModel> hand;
  Admission admission;
  Metrics metrics;
  httplib::Server http;
  std::string model_body;                      // GET /v1/model, fixed at start-up
  std::optional<deploy::ViewerAssets> viewer;  // three.js for ?viewer=1, when installed
  std::string viewer_missing;                  // why not, for the 400 of a ?viewer=1 request
  std::mutex log_mu;
  std::unique_ptr<ConnectionDeadlines> deadlines;  // from bind(), when the port is known
  bool bound = false;
  // stop() may come before run() has started listening (a signal right after start-up): the
  // two flags make either order end the loop (both sequentially consistent).
  std::atomic<bool> stop_requested{false}, in_run{false};

  explicit Impl(const ServeOptions& opts) : o(opts), admission(opts.workers, opts.queue) {}

  void log(const httplib::Request& req, const httplib::Response& res) {
    std::lock_guard<std::mutex> lock(log_mu);
    std::cerr << "serve: " << req.remote_addr << " " << req.method << " " << req.path << " "
              << res.status << "\n";
  }

  static std::string endpoint(const std::string& path) {
    for (const char* p : {"/v1/infer", "/v1/schema", "/v1/model", "/healthz", "/metrics"})
      if (path == p) return p;
    return "other";
  }

  // One request's sampling work, bounded so that no request holds a worker for long: grasps x
  // solver steps x DiT passes per step (4 for RKMK4, twice with CFG's unconditional rows).
  void check_work(const sampling::SamplerOptions& so) const {
    const bool flow = models[0]->config().method == model::Method::Flow;
    const int64_t steps = flow ? so.ode.steps : so.sde.steps;
    const int64_t per_step = (flow && so.ode.solver == generative::OdeSolver::RK4 ? 4 : 1) *
                             (so.cfg_weight != 1 ? 2 : 1);
    const long double work = static_cast<long double>(so.grasps) * steps * per_step;
    check(work <= static_cast<long double>(o.max_grasp_steps), "options",
          "grasps x steps x passes per step = " + std::to_string(so.grasps) + " x " +
              std::to_string(steps) + " x " + std::to_string(per_step) +
              " is above this server's limit of " + std::to_string(o.max_grasp_steps) +
              " per hand (serve --max-grasp-steps)");
  }

  // The bodies of replies the library makes itself (404, 413, 400 for a malformed request).
  void library_error(const httplib::Request& req, httplib::Response& res) const {
    if (res.status == 413)
      error_reply(res, 413,
                  "request body over the limit of " + std::to_string(o.max_body_bytes) +
                      " bytes (--max-body-mb)");
    else if (res.status == 404)
      error_reply(res, 404,
                  "no route " + req.method + " " + req.path.substr(0, 200) + " (" + kRoutes + ")");
    else if (res.status == 414)
      error_reply(res, 414,
                  "the request line is over the limit of " +
                      std::to_string(CPPHTTPLIB_REQUEST_URI_MAX_LENGTH) + " bytes");
    else if (res.status == 400 && req.method == "POST" && req.is_multipart_form_data())
      error_reply(res, 400,
                  "the multipart/form-data body does not parse with the boundary its "
                  "Content-Type names: every part must begin with a line '--' + boundary, and "
                  "the body must end with '--' + boundary + '--'");
    else
      error_reply(res, res.status,
                  "malformed HTTP request: the request line or a header does not follow "
                  "HTTP/1.1, or a header line is over " +
                      std::to_string(CPPHTTPLIB_HEADER_MAX_LENGTH) + " bytes");
  }

  bool authorised(const httplib::Request& req) const {
    if (o.token.empty()) return true;
    const std::string h = req.get_header_value("Authorization");
    const std::string scheme = "Bearer ";
    return h.size() > scheme.size() && h.compare(0, scheme.size(), scheme) == 0 &&
           constant_time_equal(h.substr(scheme.size()), o.token);
  }

  void infer(const httplib::Request& req, httplib::Response& res) {
    const auto t0 = Clock::now();
    const auto deadline = t0 + std::chrono::duration_cast<Clock::duration>(
                                   std::chrono::duration<double>(o.timeout_s));
    std::string scratch_path;
    try {
      check(!req.has_header(kRefusedHeader), "request", req.get_header_value(kRefusedHeader));
      bool with_viewer = false;
      for (const auto& [key, value] : req.params) {
        check(key == "viewer", "request",
              "unknown query parameter '" + key.substr(0, 100) + "' (/v1/infer takes viewer=1)");
        check(value == "0" || value == "1", "request",
              "query parameter 'viewer' must be 0 or 1, got '" + value.substr(0, 100) + "'");
        with_viewer = value == "1";
      }
      check(!with_viewer || viewer.has_value(), "request", "?viewer=1: " + viewer_missing);
      check(req.is_multipart_form_data(), "request",
            "expected a multipart/form-data body with the fields rgb, intrinsics, hands or "
            "boxes, and optionally depth, extrinsics, options");
      Admission::Refusal why{};
      auto ticket = admission.enter(deadline, why);
      if (!ticket) {
        res.set_header("Retry-After", "1");
        error_reply(res, 503,
                    why == Admission::Refusal::QueueFull
                        ? "server busy: " + std::to_string(o.workers) + " requests computing and " +
                              std::to_string(o.queue) + " waiting (--workers, --queue); retry"
                    : why == Admission::Refusal::TimedOut
                        ? "server busy: no worker became free within the request timeout of " +
                              format_number(o.timeout_s) + " s (--timeout); retry"
                        : "server shutting down");
        return;
      }
      // This thread's OpenMP team size (LibTorch's and OpenBLAS's), per request: the HTTP
      // library's threads start with the process default.
      if (at::get_num_threads() != o.threads) at::set_num_threads(o.threads);
      const auto slot = static_cast<size_t>(ticket->slot());
      if (o.on_admitted) o.on_admitted();
      Scratch scratch;
      scratch_path = scratch.path();
      std::vector<Part> parts;
      for (const auto& [name, f] : req.files)
        parts.push_back({name, f.filename, f.content_type, f.content});
      auto r = read_infer_request(parts, o.infer, recs[slot].has_value(), scratch.path());
      r.options.rigid_options.threads = o.threads;  // the worker's share, as its products
      check_work(r.options.sampler);
      if (r.frame.boxes_only)
        r.frame =
            deploy::reconstruct_hands(std::move(r.frame), *recs[slot], r.options.crop_rescale);
      const double decode_s = std::chrono::duration<double>(Clock::now() - t0).count();
      torch::NoGradGuard no_grad;
      std::vector<deploy::HandResult> results;
      const auto& hands = r.frame.hands.hands;
      for (size_t k = 0; k < hands.size(); ++k) {
        if (Clock::now() > deadline)
          throw Timeout("request: timed out after " + format_number(o.timeout_s) +
                        " s (--timeout) with " + std::to_string(k) + " of " +
                        std::to_string(hands.size()) + " hands done");
        const auto* depth = r.frame.depth ? &*r.frame.depth : nullptr;
        results.push_back(deploy::infer_hand(models[slot], *hand, r.frame.rgb, depth, r.frame.K,
                                             hands[k], r.options));
      }
      auto doc =
          deploy::infer_document(r.frame, results, r.options, {o.model, o.hand, o.reconstructor});
      if (with_viewer)
        doc["viewer_html"] =
            deploy::viewer_html(doc, r.frame, results, r.options.gripper, 10, *viewer);
      json_reply(res, 200, doc);
      deploy::StageTimes sum;
      for (const auto& h : results) {
        sum.crop += h.times.crop, sum.backbone += h.times.backbone;
        sum.encoder += h.times.encoder, sum.sampling += h.times.sampling;
        sum.icp += h.times.icp, sum.ranking += h.times.ranking;
      }
      metrics.observe("decode", decode_s);
      const std::pair<const char*, double> stages[] = {
          {"crop", sum.crop},         {"backbone", sum.backbone}, {"encoder", sum.encoder},
          {"sampling", sum.sampling}, {"icp", sum.icp},           {"ranking", sum.ranking}};
      for (const auto& [stage, ms] : stages) metrics.observe(stage, ms / 1000.0);
      metrics.observe("request", std::chrono::duration<double>(Clock::now() - t0).count());
    } catch (const Timeout& e) {
      error_reply(res, 504, one_line(e.what()));
    } catch (const Error& e) {
      error_reply(res, 400, one_line(without_folder(e.what(), scratch_path)));
    } catch (const std::bad_alloc&) {
      error_reply(res, 500, "internal error: out of memory");
    } catch (const std::exception& e) {
      error_reply(res, 500, "internal error: " + one_line(without_folder(e.what(), scratch_path)));
    }
  }

  void routes() {
    // The token is checked in the handlers, after the body was read (at most the size limit):
    // refusing before it would make the server stop reading mid-upload, and a client still
    // sending sees a broken connection instead of the 401. Every handler also tells the
    // connection deadlines that the request is computing, then how long its reply is.
    using Handler = std::function<void(const httplib::Request&, httplib::Response&)>;
    const auto tracked = [this](bool guarded, bool takes_query, Handler h) {
      return [this, guarded, takes_query, h](const httplib::Request& req, httplib::Response& res) {
        if (deadlines) deadlines->computing(peer_of(req));
        if (guarded && !authorised(req)) {
          res.set_header("WWW-Authenticate", "Bearer");
          error_reply(res, 401, "missing or wrong bearer token (Authorization: Bearer <token>)");
        } else if (!takes_query && !req.params.empty()) {
          error_reply(res, 400,
                      "unknown query parameter '" + req.params.begin()->first.substr(0, 100) +
                          "' (" + req.method + " " + req.path + " takes none)");
        } else {
          h(req, res);
        }
        if (deadlines) deadlines->replying(peer_of(req), res.body.size());
      };
    };
    http.Post("/v1/infer",
              tracked(true, true, [this](const httplib::Request& req, httplib::Response& res) {
                infer(req, res);
              }));
    http.Get("/v1/schema",
             tracked(true, false, [](const httplib::Request&, httplib::Response& res) {
               res.set_content(kInferSchema, "application/schema+json");
             }));
    http.Get("/v1/model",
             tracked(true, false, [this](const httplib::Request&, httplib::Response& res) {
               res.set_content(model_body, "application/json");
             }));
    http.Get("/healthz", tracked(false, false, [](const httplib::Request&, httplib::Response& res) {
               json_reply(res, 200, {{"status", "ok"}});
             }));
    http.Get("/metrics",
             tracked(true, false, [this](const httplib::Request&, httplib::Response& res) {
               res.set_content(metrics.render(admission.waiting(), admission.in_flight()),
                               "text/plain; version=0.0.4");
             }));
    // Replies the library makes itself (404, 413, 414, 400 for a malformed request) get a JSON
    // body like ours.
    http.set_error_handler([this](const httplib::Request& req, httplib::Response& res) {
      if (!res.body.empty()) return;
      try {
        library_error(req, res);
      } catch (...) {  // the library calls this outside its own try: nothing may escape
        res.status = 500;
        res.set_content("{\"error\": \"internal error\", \"status\": 500}\n", "application/json");
      }
    });
    // Runs once the request line and headers are read, before the body: the declared length is
    // checked here (the library would otherwise read, or skip, whatever length is declared:
    // "-1" parses as 2^64 - 1), and the body's deadline starts.
    http.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
      using R = httplib::Server::HandlerResponse;
      const auto refuse = [&](int status, const std::string& why) {
        error_reply(res, status, why);
        return R::Handled;
      };
      const size_t lengths = req.get_header_value_count("Content-Length");
      if (lengths > 1) return refuse(400, "more than one Content-Length header");
      uint64_t body = 0;
      if (lengths == 1) {
        const std::string v = req.get_header_value("Content-Length");
        if (!all_digits(v) || v.size() > 19)
          return refuse(400, "Content-Length '" + v.substr(0, 40) +
                                 "' is not a byte count (decimal digits, below 10^19)");
        body = std::stoull(v);
        if (body > o.max_body_bytes + kMaxBodyDrainBytes)
          return refuse(413, "request body of " + v + " bytes is over the limit of " +
                                 std::to_string(o.max_body_bytes) + " bytes (--max-body-mb)");
      }
      // A body must declare its length: a chunked one (or a POST without Content-Length) would
      // be buffered by the library before any size check.
      if (req.has_header("Transfer-Encoding") || (req.method == "POST" && lengths == 0))
        return refuse(411,
                      "a POST needs a Content-Length (chunked transfer encoding is not accepted)");
      // A multipart body whose boundary the library cannot use: it would refuse it before
      // reading the body, and a client still sending it would see a broken connection instead
      // of the 400. So the request is re-labelled as opaque bytes (the object is the library's
      // own, non-const; only its const view reaches us), read whole, and refused by the route
      // with the reason. A client's own header of that name is dropped first.
      auto& headers = const_cast<httplib::Request&>(req).headers;
      headers.erase(kRefusedHeader);
      if (req.is_multipart_form_data()) {
        const std::string why = boundary_problem(req.get_header_value("Content-Type"));
        if (!why.empty()) {
          headers.erase("Content-Type");
          headers.emplace("Content-Type", "application/octet-stream");
          headers.emplace(kRefusedHeader, why);
        }
      }
      if (deadlines) deadlines->headers_read(peer_of(req), body);
      return R::Unhandled;
    });
    http.set_exception_handler(
        [](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
          std::string what = "unknown exception";
          try {
            std::rethrow_exception(ep);
          } catch (const std::exception& e) {
            what = e.what();
          } catch (...) {
          }
          error_reply(res, 500, "internal error: " + one_line(what));
        });
    http.set_logger([this](const httplib::Request& req, const httplib::Response& res) {
      if (deadlines && !req.remote_addr.empty()) deadlines->answered(peer_of(req));
      metrics.count_request(endpoint(req.path), res.status);
      log(req, res);
    });
  }
};

GraspServer::GraspServer(const ServeOptions& o) : impl_(std::make_unique<Impl>(o)) {
  o.validate();
  auto& s = *impl_;
  for (int w = 0; w < o.workers; ++w) {
    s.models.push_back(model::load_model(o.model, o.device));
    s.models.back()->eval();
    if (o.reconstructor.empty())
      s.recs.emplace_back();
    else
      s.recs.emplace_back(deploy::Reconstructor(o.reconstructor));
  }
  s.hand = hand::make_hand_model(o.hand, o.regions);
  try {
    if (o.three_dir.empty()) throw Error("the server was started without three.js (three_dir)");
    s.viewer = deploy::load_viewer_assets(o.three_dir);
  } catch (const Error& e) {
    s.viewer_missing = e.what();  // the server works without the viewer; ?viewer=1 says why not
  }
  const auto info = init_runtime();
  s.model_body =
      nlohmann::json{
          {"schema", "hograspflow.model/1"},
          {"model", o.model},
          {"config", s.models[0]->config().to_json()},
          {"sampler", o.infer.sampler.to_json()},
          {"ranking", o.infer.rank.to_json()},
          {"gripper", labels::gripper_json(o.infer.gripper)},
          {"hand_model", o.hand},
          {"reconstructor",
           o.reconstructor.empty() ? nlohmann::json(nullptr) : nlohmann::json(o.reconstructor)},
          {"versions",
           {{"hograspflow", HGF_VERSION},
            {"libtorch", info.torch},
            {"httplib", CPPHTTPLIB_VERSION},
            {"blas", info.blas}}},
          {"device", o.device},
          {"workers", o.workers},
          {"threads_per_worker", o.threads},
          {"queue", o.queue},
          {"max_body_bytes", o.max_body_bytes},
          {"timeout_s", o.timeout_s},
          {"read_timeout_s", o.read_timeout_s},
          {"connections", o.connections},
          {"max_grasp_steps", o.max_grasp_steps},
          {"token_required", !o.token.empty()},
          {"viewer", s.viewer ? nlohmann::json(s.viewer->version) : nlohmann::json(nullptr)},
          {"form_fields", form_fields()},
          {"option_fields", option_fields()}}
          .dump(1) +
      "\n";
  // The HTTP library's thread pool: one thread per open connection, so the workers, the waiting
  // requests, and `connections` more being read or answered (/healthz, /metrics, the 503s of a
  // full queue, slow senders until their deadline).
  const size_t pool = static_cast<size_t>(o.workers + o.queue + o.connections);
  s.http.new_task_queue = [pool] { return new httplib::ThreadPool(pool); };
  s.http.set_payload_max_length(o.max_body_bytes);
  // Per read and write: ConnectionDeadlines bounds the whole request and reply; these are the
  // fallback where it cannot watch (no /proc), a little longer so as not to pre-empt it.
  const auto per_read = static_cast<time_t>(std::ceil(o.read_timeout_s)) + 5;
  s.http.set_read_timeout(per_read, 0);
  s.http.set_write_timeout(per_read, 0);
  // One request per connection (every reply says "Connection: close"): the library does not
  // honour a handler's "Connection: close", so after a request it could not parse it would read
  // the rest as the next request and answer that too; and an idle keep-alive connection would
  // hold a pool thread. A new local connection costs far less than one inference.
  s.http.set_keep_alive_max_count(1);
  s.routes();
}

GraspServer::~GraspServer() = default;

int GraspServer::bind() {
  auto& s = *impl_;
  int port = s.o.port;
  if (port == 0)
    port = s.http.bind_to_any_port(s.o.bind);
  else if (!s.http.bind_to_port(s.o.bind, port))
    port = -1;
  check(port > 0, "serve",
        "cannot listen on " + s.o.bind + ":" + std::to_string(s.o.port) +
            " (address in use, or not an address of this machine?)");
  ConnectionDeadlines::Options d;
  d.head_s = s.o.read_timeout_s;
  s.deadlines = std::make_unique<ConnectionDeadlines>(port, d);
  s.bound = true;
  return port;
}

void GraspServer::run() {
  auto& s = *impl_;
  check(s.bound, "serve", "run() before bind()");
  s.in_run = true;
  if (!s.stop_requested) s.http.listen_after_bind();
  s.in_run = false;
}

void GraspServer::stop() {
  auto& s = *impl_;
  s.stop_requested = true;
  // run() has passed its check: wait for the loop to be up (or gone), then end it.
  while (s.in_run && !s.http.is_running())
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  s.http.stop();
}

}  // namespace hgf::serve
