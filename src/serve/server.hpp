// `hograspflow serve`: the deployment pipeline as a long-running HTTP/1.1 JSON service
// (cpp-httplib), so a robot stack pays LibTorch's start-up and the model load once. Routes:
//   POST /v1/infer   multipart form (serve/request.hpp) -> the hograspflow.infer/1 document, the
//                    same one `hograspflow infer` writes as grasps.json; ?viewer=1 adds the
//                    viewer page (infer --viewer's viewer.html) as the field "viewer_html"
//   GET  /v1/schema  that document's JSON Schema
//   GET  /v1/model   the model's config, sampler defaults, gripper, versions, workers, limits
//   GET  /healthz    {"status": "ok"} (never needs the token)
//   GET  /metrics    Prometheus text: requests by endpoint and status, latency histograms per
//                    stage, queue depth, requests in flight
// Behaviour under load and bad input (docs/deployment.md, "Grasp server"): `workers` requests
// are computed at once, each by its own model copy with `threads` intra-op threads; `queue` more
// wait, and one beyond that gets 503 with Retry-After; a body above `max_body_bytes` gets 413; a
// request still waiting or computing after `timeout_s` gets 503 (waiting) or 504 (computing,
// checked between hands); an invalid input gets 400 with the CLI's message for it; an error of
// ours gets 500. Every reply is a whole JSON document. stop() stops accepting and returns from
// run() once every accepted request has been answered.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "deploy/pipeline.hpp"

namespace hgf::serve {

struct ServeOptions {
  std::string model;                // model folder (config.json + model.safetensors)
  std::string device = "cpu";       // resolved: "cpu" or "cuda:N" (core/device.hpp)
  std::string hand = "procedural";  // hand model the network was trained with, or MANO .npz
  std::string regions;              // CPF regions for a MANO hand model
  std::string reconstructor;        // TorchScript reconstructor: lets requests send boxes
  deploy::InferOptions infer;       // defaults of every request (sampler, ranking, gripper)
  std::string bind = "127.0.0.1";   // loopback only unless asked
  int port = 8080;                  // 0: a free port, chosen by the system (see bind())
  int workers = 1;                  // requests computed at once (one model copy each)
  int queue = 4;                    // requests waiting for a worker beyond those
  int threads = 1;                  // intra-op threads per worker
  std::size_t max_body_bytes = std::size_t{64} << 20;  // 413 above
  double timeout_s = 60;                               // per request: waiting + computing
  // Sending a request: its line and headers within this, its body within this plus 1 s per
  // 256 KiB; reading the reply likewise (the connection is closed past it: slowloris).
  double read_timeout_s = 10;
  // Connections read or answered at once beyond the workers and the queue (one thread each).
  int connections = 32;
  std::string token;      // bearer token required on every route but /healthz
  std::string three_dir;  // the npm package three, for ?viewer=1 (deploy/viewer.hpp)
  // Sampling work of one hand: grasps x steps x DiT passes per step (RKMK4 4, CFG x2); about
  // 10 s of one worker for the bundled model here (100 grasps x 20 Euler steps is 2000).
  int64_t max_grasp_steps = 200000;
  // Called by the worker that admitted a request, before it reads the parts (tests hold a
  // worker with it).
  std::function<void()> on_admitted;
  // Throws hgf::Error naming the option out of range.
  void validate() const;
};

// The token of a --token-file: its content without trailing white space; an empty, oversized
// (over 4 KiB) or non-printable token is an error naming the file.
std::string read_token_file(const std::string& path);

// Equal strings, in time that depends only on their lengths (no early exit on the first
// different byte, which would let a client find the token byte by byte).
bool constant_time_equal(const std::string& a, const std::string& b);

class GraspServer {
 public:
  // Validates the options and loads the model (once per worker), the hand model and the
  // reconstructor; throws hgf::Error as the CLI's loaders do.
  explicit GraspServer(const ServeOptions& o);
  ~GraspServer();
  GraspServer(const GraspServer&) = delete;
  GraspServer& operator=(const GraspServer&) = delete;

  // Binds the listening socket; returns the port (the chosen one for port 0). An address in use
  // or not available is an hgf::Error.
  int bind();
  // Serves until stop(); returns once the accepted requests have been answered. bind() first.
  void run();
  // Stops accepting; thread-safe (not async-signal-safe: call it from a thread, not a handler).
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace hgf::serve
