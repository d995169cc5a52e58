#include "deploy/viewer.hpp"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/error.hpp"
#include "core/json_io.hpp"
#include "geometry/pose_io.hpp"

namespace hgf::deploy {

namespace sfs = std::filesystem;

namespace {

std::string read_text(const std::string& path, const std::string& three_dir) {
  std::ifstream f(path, std::ios::binary);
  check(static_cast<bool>(f), three_dir,
        "three.js is not installed here (missing " + sfs::path(path).filename().string() +
            "): the viewer inlines the pinned npm package `three`; run scripts/setup, which "
            "installs it (npm install --prefix build/third_party three@<pinned>)");
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

std::string base64(const void* data, size_t n) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  const auto* p = static_cast<const unsigned char*>(data);
  std::string out;
  out.reserve((n + 2) / 3 * 4);
  for (size_t i = 0; i < n; i += 3) {
    const uint32_t b = (uint32_t{p[i]} << 16) | (i + 1 < n ? uint32_t{p[i + 1]} << 8 : 0) |
                       (i + 2 < n ? uint32_t{p[i + 2]} : 0);
    out += k[(b >> 18) & 63];
    out += k[(b >> 12) & 63];
    out += i + 1 < n ? k[(b >> 6) & 63] : '=';
    out += i + 2 < n ? k[b & 63] : '=';
  }
  return out;
}

template <class T>
std::string base64(const std::vector<T>& v) {
  return base64(v.data(), v.size() * sizeof(T));
}

std::string data_url(const std::string& js) {
  return "data:text/javascript;base64," + base64(js.data(), js.size());
}

// JSON inside <script>: a "</script" or "<!--" in a string would end or change the element;
// every '<' (only ever inside a JSON string) is written as the escape \u003c instead.
std::string script_safe(const std::string& json) {
  std::string out;
  out.reserve(json.size());
  for (char c : json)
    if (c == '<')
      out += "\\u003c";
    else
      out += c;
  return out;
}

nlohmann::json scene_json(const nlohmann::json& document, const Frame& frame,
                          const std::vector<HandResult>& results, const labels::Gripper& gripper,
                          int draw, int stride) {
  nlohmann::json hands = nlohmann::json::array();
  for (size_t k = 0; k < results.size(); ++k) {
    const auto& r = results[k];
    const auto& doc_hand = document.at("hands").at(k);
    std::vector<float> vertices;
    for (Eigen::Index i = 0; i < r.vertices_cam.rows(); ++i)
      for (int c = 0; c < 3; ++c) vertices.push_back(static_cast<float>(r.vertices_cam(i, c)));
    std::vector<uint32_t> faces;
    for (Eigen::Index i = 0; i < r.faces.rows(); ++i)
      for (int c = 0; c < 3; ++c) faces.push_back(static_cast<uint32_t>(r.faces(i, c)));
    nlohmann::json grasps = nlohmann::json::array();
    const auto& listed = doc_hand.at("grasps");
    const size_t n = std::min(listed.size(), static_cast<size_t>(std::max(draw, 0)));
    for (size_t g = 0; g < n; ++g) {
      const auto& e = listed[g];
      nlohmann::json boxes = nlohmann::json::array();
      for (const auto& b : gripper.boxes(e.at("width").get<double>()))
        boxes.push_back({{"size", {b.size.x(), b.size.y(), b.size.z()}},
                         {"pose", pose_to_json(b.pose.matrix())}});
      grasps.push_back({{"rank", e.at("rank")},
                        {"score", e.at("score")},
                        {"width", e.at("width")},
                        {"width_source", e.at("width_source")},
                        {"collision_points", e.at("collision_points")},
                        {"colliding", e.at("colliding")},
                        {"contact_points", e.at("contact_points")},
                        {"contact_colliding", e.at("contact_colliding")},
                        {"too_wide", e.at("too_wide")},
                        {"T_cam_grasp", e.at("T_cam_grasp")},
                        {"boxes", boxes}});
    }
    hands.push_back({{"is_right", r.detection.right},
                     {"taxonomy_top", doc_hand.at("taxonomy_top")},
                     {"kept", doc_hand.at("kept")},
                     {"generated", doc_hand.at("generated")},
                     {"T_cam_wrist", pose_to_json(r.T_cam_wrist)},
                     {"vertices", base64(vertices)},
                     {"faces", base64(faces)},
                     {"contact", base64(r.contact)},
                     {"grasps", grasps}});
  }
  std::vector<float> points;
  std::vector<uint8_t> colours;
  if (frame.depth) {
    const auto& d = *frame.depth;
    for (int v = 0; v < d.height; v += stride)
      for (int u = 0; u < d.width; u += stride) {
        const size_t p =
            static_cast<size_t>(v) * static_cast<size_t>(d.width) + static_cast<size_t>(u);
        const float z = d.metres[p];
        if (!(z > 0)) continue;
        const Eigen::Vector3d x = frame.K.ray(u + 0.5, v + 0.5) * z;
        for (int c = 0; c < 3; ++c) {
          points.push_back(static_cast<float>(x[c]));
          colours.push_back(frame.rgb.rgb[3 * p + static_cast<size_t>(c)]);
        }
      }
  }
  return {{"hands", hands},
          {"points", base64(points)},
          {"colours", base64(colours)},
          {"T_base_cam", frame.T_base_cam ? pose_to_json(*frame.T_base_cam) : nlohmann::json()},
          {"gripper", gripper.name},
          {"model", document.value("model", "")}};
}

// The page. The import map makes `three` and its OrbitControls importable from a file:// page
// with no network; the classic script before it records errors for window.viewerState.
const char* const kPage = R"hgf_viewer(<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>hograspflow viewer</title>
<style>
  html, body { margin: 0; height: 100%; font: 13px/1.35 system-ui, sans-serif; background: #1d1f24; color: #e6e6e6; }
  #app { display: flex; height: 100%; }
  #view { flex: 1; position: relative; min-width: 0; }
  #side { width: 360px; overflow-y: auto; padding: 10px 12px; background: #26292f; border-left: 1px solid #3a3d44; }
  h1 { font-size: 15px; margin: 0 0 6px; } h2 { font-size: 13px; margin: 12px 0 4px; color: #aab; }
  table { border-collapse: collapse; width: 100%; } td, th { padding: 2px 4px; text-align: right; white-space: nowrap; }
  th { color: #99a; font-weight: normal; border-bottom: 1px solid #3a3d44; }
  td.l, th.l { text-align: left; } tr.g { cursor: pointer; } tr.g:hover { background: #333843; }
  tr.sel { background: #4a4f2a !important; } .bad { color: #f08080; }
  .legend { color: #99a; font-size: 12px; margin-top: 10px; }
  .swatch { display: inline-block; width: 10px; height: 10px; margin-right: 4px; vertical-align: middle; }
</style>
<script>
  // Before anything else runs: every error the page meets is recorded for window.viewerState.
  window.viewerErrors = [];
  window.addEventListener('error', (e) => window.viewerErrors.push(String(e.message || e)));
  window.addEventListener('unhandledrejection', (e) => window.viewerErrors.push(String(e.reason)));
  const consoleError = console.error.bind(console);
  console.error = (...a) => { window.viewerErrors.push(a.map(String).join(' ')); consoleError(...a); };
  window.viewerState = { ready: false, errors: window.viewerErrors };
</script>
<script type="importmap">@IMPORTMAP@</script>
<script type="application/json" id="viewer-data">@DATA@</script>
</head>
<body>
<div id="app"><div id="view"></div><div id="side"></div></div>
<pre id="viewer-state" hidden></pre>
<script type="module">
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const data = JSON.parse(document.getElementById('viewer-data').textContent);
const bytes = (s) => Uint8Array.from(atob(s), (c) => c.charCodeAt(0));
const floats = (s) => new Float32Array(bytes(s).buffer);
const uints = (s) => new Uint32Array(bytes(s).buffer);
// Row-major 4x4 (the document's T_a_b) as a three.js matrix.
const mat4 = (T) => new THREE.Matrix4().set(...T.flat());

const view = document.getElementById('view');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio || 1);
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x1d1f24);
scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(0.3, 1, 0.5);
scene.add(sun);
// Camera frame C (OpenCV: x right, y down, z forward) shown with +y up: rotate by pi about x.
const C = new THREE.Group();
C.matrixAutoUpdate = false;
C.matrix.makeRotationX(Math.PI);
scene.add(C);

// Depth point cloud in RGB colour.
const P = floats(data.points), colours = bytes(data.colours);
if (P.length) {
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(P, 3));
  g.setAttribute('color', new THREE.BufferAttribute(colours, 3, true));
  C.add(new THREE.Points(g, new THREE.PointsMaterial({ size: 0.0025, vertexColors: true })));
}

// Frames: the camera C at the origin, the robot base B where T_base_cam puts it (10 cm axes:
// x red, y green, z blue).
const camAxes = new THREE.AxesHelper(0.1);
C.add(camAxes);
if (data.T_base_cam) {
  const B = new THREE.AxesHelper(0.1);
  B.matrixAutoUpdate = false;
  B.matrix.copy(mat4(data.T_base_cam).invert());  // T_cam_base
  C.add(B);
}

// Score colours: a perceptual ramp (viridis end points and middle) over the shown scores.
const ramp = [new THREE.Color(0x440154), new THREE.Color(0x21918c), new THREE.Color(0xfde725)];
const allScores = data.hands.flatMap((h) => h.grasps.map((g) => g.score));
const lo = Math.min(...allScores, 0), hi = Math.max(...allScores, 1e-9);
function scoreColour(s) {
  const t = hi > lo ? (s - lo) / (hi - lo) : 1;
  const a = t < 0.5 ? ramp[0] : ramp[1], b = t < 0.5 ? ramp[1] : ramp[2];
  return a.clone().lerp(b, t < 0.5 ? 2 * t : 2 * t - 1);
}

const graspObjects = [];  // {hand, index, group, meshes}
let handVertexCount = 0;
const centre = new THREE.Vector3();
const skin = new THREE.Color(225 / 255, 180 / 255, 150 / 255), red = new THREE.Color(230 / 255, 40 / 255, 40 / 255);
data.hands.forEach((h, k) => {
  // Hand mesh, each vertex coloured from skin (no contact) to red (contact probability 1).
  const V = floats(h.vertices), F = uints(h.faces), p = floats(h.contact);
  handVertexCount += V.length / 3;
  const col = new Float32Array(V.length);
  for (let i = 0; i < V.length / 3; ++i) {
    const c = skin.clone().lerp(red, Math.min(1, Math.max(0, p[i])));
    col.set([c.r, c.g, c.b], 3 * i);
    centre.add(new THREE.Vector3(V[3 * i], V[3 * i + 1], V[3 * i + 2]));
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(V, 3));
  g.setAttribute('color', new THREE.BufferAttribute(col, 3));
  g.setIndex(new THREE.BufferAttribute(F, 1));
  g.computeVertexNormals();
  C.add(new THREE.Mesh(g, new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide })));
  // Grasps: the gripper's boxes (two fingers, palm) at T_cam_grasp, opened to the width.
  h.grasps.forEach((gr, i) => {
    const group = new THREE.Group();
    group.matrixAutoUpdate = false;
    group.matrix.copy(mat4(gr.T_cam_grasp));
    const material = new THREE.MeshLambertMaterial({ color: scoreColour(gr.score), transparent: true, opacity: i === 0 ? 0.85 : 0.45, depthWrite: i === 0 });
    const meshes = gr.boxes.map((b) => {
      const m = new THREE.Mesh(new THREE.BoxGeometry(...b.size), material);
      m.matrixAutoUpdate = false;
      m.matrix.copy(mat4(b.pose));
      m.userData = { hand: k, index: i };
      group.add(m);
      return m;
    });
    if (i === 0)  // the best grasp of the hand, outlined
      gr.boxes.forEach((b, j) => {
        const e = new THREE.LineSegments(new THREE.EdgesGeometry(meshes[j].geometry),
                                         new THREE.LineBasicMaterial({ color: 0xffffff }));
        e.matrixAutoUpdate = false;
        e.matrix.copy(meshes[j].matrix);
        group.add(e);
      });
    C.add(group);
    graspObjects.push({ hand: k, index: i, group, material, meshes, colour: material.color.clone(), opacity: material.opacity });
  });
});
if (handVertexCount) centre.divideScalar(handVertexCount);
const centreView = centre.clone().applyMatrix4(C.matrix);

// The view: 45 cm from the hands, from the side of the real camera turned 35 degrees about the
// vertical and raised, so that the approach directions show (the camera's own view is overlay.png).
const camera = new THREE.PerspectiveCamera(50, 1, 0.005, 50);
const back = centreView.clone().negate().normalize();
back.applyAxisAngle(new THREE.Vector3(0, 1, 0), 0.6);
back.y += 0.35;
back.normalize();
camera.position.copy(centreView).addScaledVector(back, 0.45);
const controls = new OrbitControls(camera, renderer.domElement);
controls.target.copy(centreView);
controls.update();

// Side panel: per hand the taxonomy top-5 and the grasp list; a click selects a grasp.
const side = document.getElementById('side');
const fix = (v, d) => (typeof v === 'number' && isFinite(v) ? v.toFixed(d) : '–');
const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;' }[c]));
let html = '<h1>hograspflow</h1><div class="legend">' + esc(data.model) + '<br>camera frame C at the origin (x red, y green, z blue)' +
  (data.T_base_cam ? '; robot base B from T_base_cam' : '') + '. Drag to orbit, scroll to zoom, right-drag to pan; click a grasp.</div>';
data.hands.forEach((h, k) => {
  html += `<h2>hand ${k} (${h.is_right ? 'right' : 'left'}): ${h.kept} of ${h.generated} grasps kept</h2><table>` +
    '<tr><th class="l">GRASP type</th><th>p</th></tr>' +
    h.taxonomy_top.map((t) => `<tr><td class="l">${esc(t.name)}</td><td>${fix(t.probability, 3)}</td></tr>`).join('') +
    '</table><table><tr><th>rank</th><th>score</th><th>width mm</th><th class="l">width from</th><th>collisions</th></tr>';
  h.grasps.forEach((g, i) => {
    const c = scoreColour(g.score).getHexString();
    const flags = (g.colliding ? ' colliding' : '') + (g.too_wide ? ' too wide' : '') +
      (g.contact_colliding ? ' hits the contacts' : '');
    const counted = (g.collision_points < 0 ? 'depth not checked' : g.collision_points) +
      (g.contact_points < 0 ? '' : `, contacts ${g.contact_points}`);
    html += `<tr class="g" data-hand="${k}" data-index="${i}"><td><span class="swatch" style="background:#${c}"></span>${g.rank}</td>` +
      `<td>${fix(g.score, 3)}</td><td>${fix(1000 * g.width, 1)}</td><td class="l">${esc(g.width_source.split(':')[0])}</td>` +
      `<td class="${flags ? 'bad' : ''}">${counted}${flags}</td></tr>`;
  });
  html += '</table>';
});
side.innerHTML = html;

function select(hand, index) {
  for (const o of graspObjects) {
    const on = o.hand === hand && o.index === index;
    o.material.opacity = hand < 0 ? o.opacity : on ? 0.9 : 0.15;
    o.material.color.copy(on ? new THREE.Color(0xff8c1a) : o.colour);
  }
  for (const tr of side.querySelectorAll('tr.g'))
    tr.classList.toggle('sel', +tr.dataset.hand === hand && +tr.dataset.index === index);
  window.viewerState.selected = hand < 0 ? null : { hand, rank: data.hands[hand].grasps[index].rank };
  publish();
}
side.addEventListener('click', (e) => {
  const tr = e.target.closest('tr.g');
  if (tr) select(+tr.dataset.hand, +tr.dataset.index);
});
const ray = new THREE.Raycaster(), mouse = new THREE.Vector2();
renderer.domElement.addEventListener('click', (e) => {
  const r = renderer.domElement.getBoundingClientRect();
  mouse.set(((e.clientX - r.left) / r.width) * 2 - 1, -((e.clientY - r.top) / r.height) * 2 + 1);
  ray.setFromCamera(mouse, camera);
  const hit = ray.intersectObjects(graspObjects.flatMap((o) => o.meshes))[0];
  if (hit) select(hit.object.userData.hand, hit.object.userData.index); else select(-1, -1);
});

function resize() {
  const w = view.clientWidth || 800, h = view.clientHeight || 600;
  renderer.setSize(w, h);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();
function publish() {
  document.getElementById('viewer-state').textContent = JSON.stringify(window.viewerState);
}
renderer.setAnimationLoop(() => { controls.update(); renderer.render(scene, camera); });
renderer.render(scene, camera);
Object.assign(window.viewerState, {
  ready: true, hands: data.hands.length, grasps: graspObjects.length, points: P.length / 3,
  handVertices: handVertexCount, selected: null, three: THREE.REVISION,
});
publish();
</script>
</body>
</html>
)hgf_viewer";

void replace_once(std::string& s, const std::string& key, const std::string& value) {
  const auto at = s.find(key);
  s.replace(at, key.size(), value);
}

}  // namespace

ViewerAssets load_viewer_assets(const std::string& three_dir) {
  ViewerAssets a;
  a.three = read_text((sfs::path(three_dir) / "build/three.module.min.js").string(), three_dir);
  a.orbit_controls = read_text(
      (sfs::path(three_dir) / "examples/jsm/controls/OrbitControls.js").string(), three_dir);
  const auto package = (sfs::path(three_dir) / "package.json").string();
  a.version = read_json_file(package, "three's package.json").value("version", "");
  return a;
}

std::string viewer_html(const nlohmann::json& document, const Frame& frame,
                        const std::vector<HandResult>& results, const labels::Gripper& gripper,
                        int draw, const ViewerAssets& assets, int stride) {
  const nlohmann::json imports = {
      {"imports",
       {{"three", data_url(assets.three)},
        {"three/addons/controls/OrbitControls.js", data_url(assets.orbit_controls)}}}};
  std::string page = kPage;
  // replace_once takes the first occurrence, which is the template's own either way: the import
  // map's placeholder precedes the data element in the page, and base64 has no '@'.
  replace_once(page, "@DATA@",
               script_safe(scene_json(document, frame, results, gripper, draw, stride)
                               .dump(-1, ' ', false, nlohmann::json::error_handler_t::replace)));
  replace_once(page, "@IMPORTMAP@", imports.dump());
  return page;
}

}  // namespace hgf::deploy
