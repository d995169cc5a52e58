// `serve`: the grasp server (serve/server.hpp) in the foreground until SIGTERM or SIGINT, which
// stop it gracefully: no new connection is accepted, every accepted request is answered, and the
// process exits 0.
#include <fcntl.h>
#include <pthread.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <iostream>
#include <thread>

#include "cli/commands.hpp"
#include "cli/common.hpp"
#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/runtime.hpp"
#include "deploy/infer.hpp"
#include "serve/server.hpp"

namespace hgf::cli {

namespace {

// The self-pipe: the handler only writes a byte (async-signal-safe); a thread reads it and
// stops the server, whichever thread the signal was delivered to.
int g_signal_pipe[2] = {-1, -1};

extern "C" void on_stop_signal(int) {
  const char b = 1;
  [[maybe_unused]] const auto n = ::write(g_signal_pipe[1], &b, 1);
}

}  // namespace

void add_serve_commands(CLI::App& app, Commands& cmds) {
  auto* sub = app.add_subcommand(
      "serve",
      "HTTP/1.1 grasp service: POST /v1/infer (multipart: rgb, depth, intrinsics, hands|boxes, "
      "extrinsics, options) returns infer's grasps.json document; GET /v1/schema, /v1/model, "
      "/healthz, /metrics (docs/deployment.md, \"Grasp server\")");
  struct Args {
    std::string model, hand = "procedural", regions, reconstructor, gripper, bind = "127.0.0.1";
    std::string token_file, ready_file, device = "cpu";
    int port = 8080, workers = 1, queue = 4, threads = 0, connections = 32;
    double max_body_mb = 64, timeout = 60, read_timeout = 10;
    int64_t max_grasp_steps = 200000;
    SamplerArgs s;
  };
  auto a = std::make_shared<Args>();
  sub->add_option("--model", a->model, "model folder (default models/hograspflow-small)");
  add_device_option(sub, a->device);
  sub->add_option("--hand", a->hand,
                  "hand model the network was trained with: procedural or MANO_RIGHT.npz");
  sub->add_option("--regions", a->regions, "CPF region file for a MANO hand model");
  sub->add_option("--reconstructor", a->reconstructor,
                  "TorchScript hand reconstructor: requests may then send 'boxes' instead of "
                  "'hands' (tools/export_wilor.md)");
  sub->add_option("--gripper", a->gripper, "gripper JSON (default: Robotiq 2F-85-like)");
  sub->add_option("--bind", a->bind,
                  "address to listen on (default 127.0.0.1: this machine only; 0.0.0.0 for every "
                  "interface)");
  sub->add_option("--port", a->port,
                  "TCP port (0: a free one, printed and written to --ready-file)")
      ->check(CLI::Range(0, 65535));
  sub->add_option("--workers", a->workers,
                  "requests computed at once (each loads its own model copy)")
      ->check(CLI::Range(1, 64));
  sub->add_option("--queue", a->queue,
                  "requests waiting for a worker; one more gets 503 with Retry-After")
      ->check(CLI::Range(0, 1024));
  sub->add_option("--threads", a->threads,
                  "intra-op threads per worker (default: HGF_THREADS or the hardware threads, "
                  "divided among the workers)")
      ->check(CLI::Range(0, 256));
  sub->add_option("--max-body-mb", a->max_body_mb, "largest request body in MiB (413 above)")
      ->check(CLI::Range(0.001, 1024.0));
  sub->add_option("--timeout", a->timeout,
                  "seconds a request may wait and compute (503 while waiting, 504 computing)")
      ->check(CLI::Range(0.001, 3600.0));
  sub->add_option("--read-timeout", a->read_timeout,
                  "seconds a client has to send a request's line and headers (its body: this plus "
                  "1 s per 256 KiB; reading the reply likewise); the connection is closed beyond")
      ->check(CLI::Range(0.001, 3600.0));
  sub->add_option("--connections", a->connections,
                  "connections read or answered at once beyond the workers and the queue")
      ->check(CLI::Range(1, 1024));
  sub->add_option("--max-grasp-steps", a->max_grasp_steps,
                  "largest sampling work of one hand a request may ask: grasps x steps x DiT "
                  "passes per step (RKMK4 4, CFG x2); 400 above (default 200000, ~10 s here)")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 40));
  sub->add_option("--token-file", a->token_file,
                  "file holding a bearer token every route but /healthz then requires");
  sub->add_option("--ready-file", a->ready_file,
                  "written (atomically) with the port once the server accepts connections");
  add_sampler_args(sub, a->s);
  cmds.add(sub, [a] {
    serve::ServeOptions o;
    o.model = a->model.empty()
                  ? (std::filesystem::path(HGF_SOURCE_DIR) / "models/hograspflow-small").string()
                  : a->model;
    o.device = command_device(a->device, "serve");
    o.hand = a->hand;
    o.regions = a->regions;
    o.reconstructor = a->reconstructor;
    if (!a->gripper.empty()) o.infer.gripper = labels::load_gripper(a->gripper);
    o.infer.sampler = sampler_options(a->s, deploy::model_sampler_options(o.model));
    o.infer.rank = deploy::model_rank_options(o.model);  // a request's options go on top
    o.bind = a->bind;
    o.port = a->port;
    o.workers = a->workers;
    o.queue = a->queue;
    o.threads = a->threads > 0 ? a->threads : std::max(1, init_runtime().threads / a->workers);
    o.max_body_bytes = static_cast<std::size_t>(a->max_body_mb * 1024 * 1024);
    o.timeout_s = a->timeout;
    o.read_timeout_s = a->read_timeout;
    o.connections = a->connections;
    o.max_grasp_steps = a->max_grasp_steps;
    o.three_dir = HGF_THREE_DIR;
    if (!a->token_file.empty()) o.token = serve::read_token_file(a->token_file);
    // SIGTERM / SIGINT: blocked here, before the model load and the server start any thread (they
    // inherit the mask), so only the stopper thread below takes them: a signal during the load
    // waits, and none interrupts the accept loop. The handler writes one byte to a pipe
    // (async-signal-safe); the stopper reads it and stops the server.
    sigset_t stop_signals;
    sigemptyset(&stop_signals);
    sigaddset(&stop_signals, SIGTERM);
    sigaddset(&stop_signals, SIGINT);
    ::pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
    ::signal(SIGPIPE, SIG_IGN);  // a client that hangs up must not end the process
    check(::pipe2(g_signal_pipe, O_CLOEXEC) == 0, "serve", "cannot create the signal pipe");
    struct sigaction sa {};
    sa.sa_handler = on_stop_signal;
    sa.sa_flags = SA_RESTART;
    sigemptyset(&sa.sa_mask);
    ::sigaction(SIGTERM, &sa, nullptr);
    ::sigaction(SIGINT, &sa, nullptr);

    serve::GraspServer server(o);
    const int port = server.bind();
    std::thread stopper([&server, stop_signals] {
      ::pthread_sigmask(SIG_UNBLOCK, &stop_signals, nullptr);
      char b = 0;
      while (::read(g_signal_pipe[0], &b, 1) < 0 && errno == EINTR) {
      }
      if (b == 1) std::cerr << "serve: stopping (answering the requests already accepted)\n";
      server.stop();
    });
    // However run() ends (stopped, or an error), the stopper is woken and joined.
    struct JoinStopper {
      std::thread& t;
      ~JoinStopper() {
        const char wake = 2;
        [[maybe_unused]] const auto n = ::write(g_signal_pipe[1], &wake, 1);
        t.join();
      }
    } join_stopper{stopper};

    // The ready file first: "serving" is printed only once a waiting script can connect.
    if (!a->ready_file.empty()) fs::write_file_atomic(a->ready_file, std::to_string(port) + "\n");
    std::cout << "serving " << o.model << " on http://" << o.bind << ":" << port << " ("
              << o.workers << " worker(s) x " << o.threads << " thread(s), queue " << o.queue
              << (o.token.empty() ? "" : ", bearer token required") << ")" << std::endl;
    server.run();
    std::cout << "serve: stopped" << std::endl;
    return 0;
  });
}

}  // namespace hgf::cli
