#include "orthosim/report/viewer.hpp"

#include <fmt/format.h>

#include <limits>

#include "orthosim/report/svg.hpp"

namespace orthosim::report {

std::string base64(const void* data, std::size_t size) {
  static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  const auto* bytes = static_cast<const unsigned char*>(data);
  std::string out;
  out.reserve((size + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < size; i += 3) {
    const unsigned v = (bytes[i] << 16) | (bytes[i + 1] << 8) | bytes[i + 2];
    out += table[(v >> 18) & 63];
    out += table[(v >> 12) & 63];
    out += table[(v >> 6) & 63];
    out += table[v & 63];
  }
  if (i < size) {
    unsigned v = bytes[i] << 16;
    if (i + 1 < size) v |= bytes[i + 1] << 8;
    out += table[(v >> 18) & 63];
    out += table[(v >> 12) & 63];
    out += i + 1 < size ? table[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

const std::string& viewer_script() {
  // Plain WebGL 1 with OES_element_index_uint; orbit camera about the scene centre.
  static const std::string script = R"JS(
function orthosimViewer(canvasId, scene) {
  const canvas = document.getElementById(canvasId);
  const status = document.getElementById(canvasId + '-status');
  const gl = canvas.getContext('webgl', {preserveDrawingBuffer: true, antialias: true}) ||
             canvas.getContext('experimental-webgl', {preserveDrawingBuffer: true});
  if (!gl) { canvas.dataset.status = 'no-webgl'; if (status) status.textContent = 'WebGL is not available in this browser.'; return; }
  gl.getExtension('OES_element_index_uint');
  const decode = (s, T) => { const b = atob(s); const u = new Uint8Array(b.length); for (let i = 0; i < b.length; ++i) u[i] = b.charCodeAt(i); return new T(u.buffer); };
  const compile = (type, src) => { const s = gl.createShader(type); gl.shaderSource(s, src); gl.compileShader(s); return s; };
  const program = (vs, fs) => { const p = gl.createProgram(); gl.attachShader(p, compile(gl.VERTEX_SHADER, vs)); gl.attachShader(p, compile(gl.FRAGMENT_SHADER, fs)); gl.linkProgram(p); return p; };
  const meshProgram = program(
    'attribute vec3 p; attribute vec3 n; attribute vec3 c; uniform mat4 mvp; uniform mat4 mv; varying vec3 vn; varying vec3 vc;' +
    'void main(){ vn = mat3(mv) * n; vc = c; gl_Position = mvp * vec4(p, 1.0); }',
    'precision mediump float; varying vec3 vn; varying vec3 vc; uniform vec4 colour;' +
    'void main(){ vec3 nn = normalize(vn); float l = 0.25 + 0.75 * abs(nn.z); gl_FragColor = vec4(vc * l, colour.a); }');
  const pointProgram = program(
    'attribute vec3 p; uniform mat4 mvp; uniform float size; void main(){ gl_Position = mvp * vec4(p, 1.0); gl_PointSize = size; }',
    'precision mediump float; uniform vec4 colour; void main(){ gl_FragColor = colour; }');
  const buffer = (target, data) => { const b = gl.createBuffer(); gl.bindBuffer(target, b); gl.bufferData(target, data, gl.STATIC_DRAW); return b; };
  const meshes = scene.meshes.map(m => {
    const pos = decode(m.positions, Float32Array), idx = decode(m.indices, Uint32Array);
    const nrm = new Float32Array(pos.length);
    for (let t = 0; t < idx.length; t += 3) {
      const a = idx[t] * 3, b = idx[t + 1] * 3, c = idx[t + 2] * 3;
      const ux = pos[b] - pos[a], uy = pos[b + 1] - pos[a + 1], uz = pos[b + 2] - pos[a + 2];
      const vx = pos[c] - pos[a], vy = pos[c + 1] - pos[a + 1], vz = pos[c + 2] - pos[a + 2];
      const nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
      for (const k of [a, b, c]) { nrm[k] += nx; nrm[k + 1] += ny; nrm[k + 2] += nz; }
    }
    // Per-vertex colours when given (a depth map), else the mesh's colour at every vertex.
    let col = m.colors ? decode(m.colors, Float32Array) : null;
    if (!col || col.length !== pos.length) { col = new Float32Array(pos.length); for (let i = 0; i < pos.length; i += 3) { col[i] = m.rgba[0]; col[i + 1] = m.rgba[1]; col[i + 2] = m.rgba[2]; } }
    return {pb: buffer(gl.ARRAY_BUFFER, pos), nb: buffer(gl.ARRAY_BUFFER, nrm), cb: buffer(gl.ARRAY_BUFFER, col), ib: buffer(gl.ELEMENT_ARRAY_BUFFER, idx), count: idx.length, colour: m.rgba};
  });
  const points = scene.points.map(s => ({pb: buffer(gl.ARRAY_BUFFER, decode(s.positions, Float32Array)), count: decode(s.positions, Float32Array).length / 3, colour: s.rgba, size: s.size}));
  let yaw = 0.6, pitch = 0.3, distance = scene.radius * 2.2;
  const mul = (a, b) => { const r = new Float32Array(16); for (let i = 0; i < 4; ++i) for (let j = 0; j < 4; ++j) { let s = 0; for (let k = 0; k < 4; ++k) s += a[k * 4 + j] * b[i * 4 + k]; r[i * 4 + j] = s; } return r; };
  const perspective = (fovy, aspect, near, far) => { const f = 1 / Math.tan(fovy / 2); return new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) / (near - far), -1, 0, 0, 2 * far * near / (near - far), 0]); };
  const view = () => {
    // Z (superior) up on screen, seen from anterior (−Y) at pitch 0: rotate about Z by yaw, tilt
    // by pitch, push back by distance.
    const cy = Math.cos(yaw), sy = Math.sin(yaw), cp = Math.cos(pitch), sp = Math.sin(pitch);
    const rz = new Float32Array([cy, sy, 0, 0, -sy, cy, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]);
    const rx = new Float32Array([1, 0, 0, 0, 0, sp, -cp, 0, 0, cp, sp, 0, 0, 0, -distance, 1]);
    return mul(rx, rz);
  };
  function draw() {
    gl.viewport(0, 0, canvas.width, canvas.height);
    gl.clearColor(1, 1, 1, 1); gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT); gl.enable(gl.DEPTH_TEST);
    const mv = view(), mvp = mul(perspective(0.8, canvas.width / canvas.height, scene.radius * 0.05, scene.radius * 20), mv);
    gl.useProgram(meshProgram);
    const pl = gl.getAttribLocation(meshProgram, 'p'), nl = gl.getAttribLocation(meshProgram, 'n'), cl = gl.getAttribLocation(meshProgram, 'c');
    gl.uniformMatrix4fv(gl.getUniformLocation(meshProgram, 'mvp'), false, mvp);
    gl.uniformMatrix4fv(gl.getUniformLocation(meshProgram, 'mv'), false, mv);
    for (const m of meshes) {
      gl.uniform4fv(gl.getUniformLocation(meshProgram, 'colour'), m.colour);
      gl.bindBuffer(gl.ARRAY_BUFFER, m.pb); gl.enableVertexAttribArray(pl); gl.vertexAttribPointer(pl, 3, gl.FLOAT, false, 0, 0);
      gl.bindBuffer(gl.ARRAY_BUFFER, m.nb); gl.enableVertexAttribArray(nl); gl.vertexAttribPointer(nl, 3, gl.FLOAT, false, 0, 0);
      gl.bindBuffer(gl.ARRAY_BUFFER, m.cb); gl.enableVertexAttribArray(cl); gl.vertexAttribPointer(cl, 3, gl.FLOAT, false, 0, 0);
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, m.ib); gl.drawElements(gl.TRIANGLES, m.count, gl.UNSIGNED_INT, 0);
    }
    gl.disableVertexAttribArray(nl); gl.disableVertexAttribArray(cl);
    gl.useProgram(pointProgram);
    const ppl = gl.getAttribLocation(pointProgram, 'p');
    gl.uniformMatrix4fv(gl.getUniformLocation(pointProgram, 'mvp'), false, mvp);
    gl.disable(gl.DEPTH_TEST);
    for (const s of points) {
      gl.uniform4fv(gl.getUniformLocation(pointProgram, 'colour'), s.colour);
      gl.uniform1f(gl.getUniformLocation(pointProgram, 'size'), s.size);
      gl.bindBuffer(gl.ARRAY_BUFFER, s.pb); gl.enableVertexAttribArray(ppl); gl.vertexAttribPointer(ppl, 3, gl.FLOAT, false, 0, 0);
      gl.drawArrays(gl.POINTS, 0, s.count);
    }
  }
  let dragging = null;
  canvas.addEventListener('mousedown', e => { dragging = [e.clientX, e.clientY]; });
  window.addEventListener('mouseup', () => { dragging = null; });
  window.addEventListener('mousemove', e => { if (!dragging) return; yaw += (e.clientX - dragging[0]) * 0.01; pitch += (e.clientY - dragging[1]) * 0.01; dragging = [e.clientX, e.clientY]; draw(); });
  canvas.addEventListener('wheel', e => { e.preventDefault(); distance *= Math.exp(e.deltaY * 0.001); draw(); }, {passive: false});
  draw();
  const px = new Uint8Array(canvas.width * canvas.height * 4);
  gl.readPixels(0, 0, canvas.width, canvas.height, gl.RGBA, gl.UNSIGNED_BYTE, px);
  let nonbg = 0; for (let i = 0; i < px.length; i += 4) if (px[i] < 250 || px[i + 1] < 250 || px[i + 2] < 250) ++nonbg;
  canvas.dataset.status = 'drawn'; canvas.dataset.nonbgPixels = String(nonbg);
  if (status) status.textContent = 'Drag to rotate, wheel to zoom. ' + nonbg + ' pixels drawn.';
}
)JS";
  return script;
}

std::string viewer_figure(const std::string& id, const std::string& caption,
                          const std::vector<ViewerMesh>& meshes, const std::vector<ViewerPoints>& points,
                          const std::optional<ViewerFocus>& focus) {
  // Centre the scene on its bounding box so float32 keeps sub-micrometre precision.
  Eigen::AlignedBox3d box;
  for (const auto& m : meshes) {
    if (!m.mesh) continue;
    for (const auto& v : m.mesh->vertices) box.extend(m.scene_from_mesh * v);
  }
  for (const auto& p : points) {
    for (const auto& v : p.points) box.extend(v);
  }
  Eigen::Vector3d centre = box.isEmpty() ? Eigen::Vector3d(Eigen::Vector3d::Zero()) : Eigen::Vector3d(box.center());
  double radius = box.isEmpty() ? 1.0 : std::max(1.0, 0.5 * box.diagonal().norm());
  if (focus && focus->centre.allFinite() && focus->radius_mm > 0) {
    centre = focus->centre;
    radius = std::max(1.0, focus->radius_mm);
  }
  const auto rgba = [](const std::array<float, 4>& c) { return fmt::format("[{},{},{},{}]", c[0], c[1], c[2], c[3]); };
  std::string data = fmt::format("{{\"radius\":{:.6g},\"meshes\":[", radius);
  for (std::size_t k = 0; k < meshes.size(); ++k) {
    const auto& m = meshes[k];
    std::vector<float> positions;
    std::vector<std::uint32_t> indices;
    if (m.mesh) {
      positions.reserve(m.mesh->vertices.size() * 3);
      for (const auto& v : m.mesh->vertices) {
        const Eigen::Vector3d p = m.scene_from_mesh * v - centre;
        positions.insert(positions.end(), {static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z())});
      }
      indices.reserve(m.mesh->triangles.size() * 3);
      for (const auto& t : m.mesh->triangles) {
        for (int c = 0; c < 3; ++c) indices.push_back(static_cast<std::uint32_t>(t[static_cast<std::size_t>(c)]));
      }
    }
    std::string colours;
    if (m.mesh && !m.vertex_rgb.empty() && m.vertex_rgb.size() == m.mesh->vertices.size()) {
      std::vector<float> c;
      c.reserve(m.vertex_rgb.size() * 3);
      for (const auto& v : m.vertex_rgb) c.insert(c.end(), {v[0], v[1], v[2]});
      colours = fmt::format(",\"colors\":\"{}\"", base64(c.data(), c.size() * sizeof(float)));
    }
    data += fmt::format("{}{{\"name\":\"{}\",\"rgba\":{},\"positions\":\"{}\",\"indices\":\"{}\"{}}}", k ? "," : "",
                        escape_xml(m.name), rgba(m.rgba), base64(positions.data(), positions.size() * sizeof(float)),
                        base64(indices.data(), indices.size() * sizeof(std::uint32_t)), colours);
  }
  data += "],\"points\":[";
  for (std::size_t k = 0; k < points.size(); ++k) {
    std::vector<float> positions;
    for (const auto& v : points[k].points) {
      const Eigen::Vector3d p = v - centre;
      positions.insert(positions.end(), {static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z())});
    }
    data += fmt::format("{}{{\"name\":\"{}\",\"rgba\":{},\"size\":{},\"positions\":\"{}\"}}", k ? "," : "",
                        escape_xml(points[k].name), rgba(points[k].rgba), points[k].size_px,
                        base64(positions.data(), positions.size() * sizeof(float)));
  }
  data += "]}";
  std::string legend;
  for (const auto& m : meshes) {
    legend += fmt::format("<span class=\"swatch\" style=\"background:rgb({},{},{})\"></span>{} ", int(m.rgba[0] * 255),
                          int(m.rgba[1] * 255), int(m.rgba[2] * 255), escape_xml(m.name));
  }
  for (const auto& p : points) {
    legend += fmt::format("<span class=\"swatch\" style=\"background:rgb({},{},{})\"></span>{} ({} points) ",
                          int(p.rgba[0] * 255), int(p.rgba[1] * 255), int(p.rgba[2] * 255), escape_xml(p.name),
                          p.points.size());
  }
  return fmt::format(
      "<figure class=\"viewer\"><canvas id=\"{0}\" width=\"720\" height=\"480\"></canvas>"
      "<figcaption>{1}<br>{2}<br><span id=\"{0}-status\">Loading 3-D view…</span></figcaption></figure>"
      "<script>orthosimViewer('{0}', {3});</script>",
      id, escape_xml(caption), legend, data);
}

}  // namespace orthosim::report
