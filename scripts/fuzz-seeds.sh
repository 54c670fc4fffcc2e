#!/usr/bin/env bash
# Builds the seed corpora of the fuzz targets under fuzz/corpus/<target>/ (gitignored):
# small hand-made fixtures for every reader plus cut-down copies of the real sample
# files in ../shared/data (skipped with a message when that folder is absent).
# Usage: scripts/fuzz-seeds.sh            (from the repository root)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
data="${BIPOSE_SHARED_DATA:-$root/../shared/data}"
out="$root/fuzz/corpus"
mkdir -p "$out"/{ply,obj,bop_json,meta_mat,results_csv,depth_png,gt_yml,detections_json,keyframes,checkpoint}
if [ ! -d "$data" ]; then
  echo "fuzz-seeds: $data not found; writing the synthetic seeds only" >&2
fi
python3 - "$data" "$out" "$root" <<'PY'
import json, os, struct, sys, zlib
data, out, repo = sys.argv[1], sys.argv[2], sys.argv[3]

def put(target, name, blob):
    if isinstance(blob, str):
        blob = blob.encode()
    tmp = os.path.join(out, target, "." + name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(blob)
    os.replace(tmp, os.path.join(out, target, name))

# ---------------- PLY ----------------
tri = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
       "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
put("ply", "tri_ascii.ply", tri)
put("ply", "huge_count.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\n"
    "property float x\nproperty float y\nproperty float z\nend_header\n" + "\0" * 24)
put("ply", "huge_face.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
    "property float z\nelement face 1\nproperty list uint int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n4000000000 0 1 2\n")
cloud = ("ply\nformat ascii 1.0\ncomment TextureFile tex.png\nelement vertex 4\nproperty double x\nproperty double y\n"
         "property double z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty float texture_u\n"
         "property float texture_v\nproperty ushort red\nproperty ushort green\nproperty ushort blue\n"
         "element extra 1\nproperty list uchar float junk\nend_header\n"
         "0 0 0 0 0 1 0 0 65535 0 0\n1 0 0 0 0 1 1 0 0 65535 0\n0 1 0 0 0 0 0 1 0 0 65535\n1 1 1 nan 0 inf 1 1 1 1 1\n2 0.5 0.25\n")
put("ply", "cloud_ascii.ply", cloud)
quad = bytearray(b"ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                 b"property float z\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n")
for v in [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]:
    quad += struct.pack(">3f", *v)
quad += struct.pack(">B4I", 4, 0, 1, 2, 3)
put("ply", "quad_be.ply", bytes(quad))

def header_and_body(raw):
    k = raw.index(b"end_header\n") + len(b"end_header\n")
    return raw[:k].decode(), raw[k:]

def set_count(header, element, n):
    lines = header.split("\n")
    return "\n".join(f"element {element} {n}" if l.startswith(f"element {element} ") else l for l in lines)

nv = 40
real = os.path.join(data, "lmo", "models", "obj_000001.ply")
if os.path.isfile(real):
    header, body = header_and_body(open(real, "rb").read())
    lines = body.decode().split("\n")
    nvert = int([l for l in header.split("\n") if l.startswith("element vertex")][0].split()[2])
    verts, faces = lines[:nvert], lines[nvert:]
    keep = [f for f in faces if f.strip() and all(int(i) < nv for i in f.split()[1:])][:60]
    h = set_count(set_count(header, "vertex", nv), "face", len(keep))
    put("ply", "lmo_obj1_cut_ascii.ply", h + "\n".join(verts[:nv] + keep) + "\n")
real = os.path.join(data, "lmo", "models_eval", "obj_000001.ply")
if os.path.isfile(real):
    header, body = header_and_body(open(real, "rb").read())
    nvert = int([l for l in header.split("\n") if l.startswith("element vertex")][0].split()[2])
    vb, fb = body[: nvert * 12], body[nvert * 12:]
    keep = []
    for k in range(0, len(fb), 13):
        n, a, b, c = struct.unpack("<Biii", fb[k:k + 13])
        if max(a, b, c) < nv:
            keep.append(fb[k:k + 13])
    h = set_count(set_count(header, "vertex", nv), "face", len(keep))
    put("ply", "lmo_obj1_eval_cut_binary.ply", h.encode() + vb[: nv * 12] + b"".join(keep))

# ---------------- OBJ + MTL + texture ----------------
# Input layout of the obj target: OBJ text, NUL, MTL text, NUL, texture bytes.
def png_rgb(w, h, rgb):
    raw = b"".join(b"\x00" + bytes(rgb[y * w * 3:(y + 1) * w * 3]) for y in range(h))
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xffffffff)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
quad_obj = ("mtllib m.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
            "vn 0 0 1\nusemtl mat\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")
mtl = "newmtl mat\nmap_Kd t.png\n"
tex = png_rgb(2, 2, [255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255])
put("obj", "quad_textured", quad_obj.encode() + b"\0" + mtl.encode() + b"\0" + tex)
put("obj", "quad_no_uv", b"mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl mat\nf 1 2 3\n\0" + mtl.encode() + b"\0" + tex)
put("obj", "bad_texture", quad_obj.encode() + b"\0" + mtl.encode() + b"\0not a png")
put("obj", "no_mtl", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 nan\nf 1 2 3\n\0\0")
real = os.path.join(data, "ycbv", "models", "007_tuna_fish_can", "textured.obj")
if os.path.isfile(real):
    # The first 60 vertices / texture coordinates / normals and the faces that use only them.
    lines = open(real).read().split("\n")
    keep, counts = [], {"v": 0, "vt": 0, "vn": 0}
    for l in lines:
        w = l.split()
        if not w:
            continue
        if w[0] in counts:
            if counts[w[0]] < 60:
                counts[w[0]] += 1
                keep.append(l)
        elif w[0] == "f":
            if all(int(x) <= 60 for c in w[1:] for x in c.split("/") if x):
                keep.append(l)
        elif w[0] in ("mtllib", "usemtl"):
            keep.append(l.replace("textured.mtl", "m.mtl"))
    put("obj", "ycbv_tuna_cut", "\n".join(keep).encode() + b"\0" + mtl.encode() + b"\0" + png_rgb(4, 4, [128] * 48))

# ---------------- results CSV ----------------
hdr = "scene_id,im_id,obj_id,score,R,t,time\n"
put("results_csv", "one_row.csv", hdr + "2,3,1,0.9,1 0 0 0 1 0 0 0 1,100 0 1000,0.5\n")
put("results_csv", "no_header_crlf.csv", "2,3,1,0.9,1 0 0 0 1 0 0 0 1,100 0 1000,0.5\r\n2,3,5,1e-3,0 -1 0 1 0 0 0 0 1,-1e2 2.5 7e2,0.5")
put("results_csv", "extreme.csv", hdr + "4294967295,0,0,-1,1e308 0 0 0 1 0 0 0 1,1e308 -1e308 5e-324,-1\n")
bop = os.path.join(data, "bop-results")
if os.path.isdir(bop):
    for name in sorted(os.listdir(bop)):
        if name.endswith(".csv"):
            lines = open(os.path.join(bop, name)).read().split("\n")[:12]
            put("results_csv", name[:24] + "_head.csv", "\n".join(lines) + "\n")

# ---------------- BOP JSON (first byte = kind) ----------------
import json
def pick(obj, n):
    return {k: obj[k] for k in list(obj)[:n]}
put("bop_json", "cam_small.json", b"\x00" + json.dumps({"0": {"cam_K": [572.4, 0, 325.3, 0, 573.6, 242.0, 0, 0, 1], "depth_scale": 1.0}}).encode())
put("bop_json", "gt_small.json", b"\x01" + json.dumps({"3": [{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 1000], "obj_id": 1}]}).encode())
put("bop_json", "info_small.json", b"\x02" + json.dumps({"3": [{"bbox_obj": [1, 2, 3, 4], "bbox_visib": [-1, -1, -1, -1], "px_count_all": 5, "px_count_valid": 4, "px_count_visib": 3, "visib_fract": 0.6}]}).encode())
put("bop_json", "models_small.json", b"\x03" + json.dumps({"1": {"diameter": 102.1, "min_x": -37.9, "min_y": -38.7, "min_z": -45.9, "size_x": 75.9, "size_y": 77.6, "size_z": 91.8, "symmetries_discrete": [[-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]], "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}}).encode())
put("bop_json", "camera.json", b"\x04" + json.dumps({"cx": 325.3, "cy": 242.0, "depth_scale": 1.0, "fx": 572.4, "fy": 573.6, "height": 480, "width": 640}).encode())
scene = os.path.join(data, "lmo", "test", "000002")
for kind, name in [(0, "scene_camera.json"), (1, "scene_gt.json"), (2, "scene_gt_info.json")]:
    p = os.path.join(scene, name)
    if os.path.isfile(p):
        put("bop_json", "lmo_" + name, bytes([kind]) + json.dumps(pick(json.load(open(p)), 2)).encode())
for kind, rel in [(3, ("lmo", "models", "models_info.json")), (4, ("lmo", "camera.json"))]:
    p = os.path.join(data, *rel)
    if os.path.isfile(p):
        put("bop_json", "lmo_" + rel[-1], bytes([kind]) + open(p, "rb").read())

# ---------------- MAT v5 (YCB-Video -meta.mat) ----------------
def pad8(b):
    return b + b"\0" * (-len(b) % 8)
def element(t, payload):
    return struct.pack("<II", t, len(payload)) + pad8(payload)
def matrix(name, dims, values, cls=6, data_type=9, fmt="d"):
    flags = element(6, struct.pack("<II", cls, 0))
    dim = element(5, struct.pack("<%di" % len(dims), *dims))
    nm = element(1, name.encode())
    real = element(data_type, struct.pack("<%d%s" % (len(values), fmt), *values))
    return element(14, flags + dim + nm + real)
def mat_header():
    text = b"MATLAB 5.0 MAT-file, written by bipose fuzz-seeds"
    return text.ljust(116, b" ") + b"\0" * 8 + struct.pack("<H", 0x0100) + b"IM"
def column_major(rows):
    r, c = len(rows), len(rows[0])
    return [rows[i][j] for j in range(c) for i in range(r)]
pose = [[1, 0, 0, 0.1], [0, 1, 0, -0.05], [0, 0, 1, 0.8]]
K = [[1066.778, 0, 312.9869], [0, 1067.487, 241.3109], [0, 0, 1]]
els = [matrix("poses", [3, 4, 2], column_major(pose) * 2), matrix("cls_indexes", [2, 1], [1, 13]),
       matrix("factor_depth", [1, 1], [10000]), matrix("intrinsic_matrix", [3, 3], column_major(K)),
       matrix("center", [2, 2], [320, 100, 240, 50])]
put("meta_mat", "synthetic_plain.mat", mat_header() + b"".join(els))
comp = [struct.pack("<II", 15, len(z)) + z for z in (zlib.compress(e) for e in els)]
put("meta_mat", "synthetic_compressed.mat", mat_header() + b"".join(comp))
put("meta_mat", "single_pose_uint8.mat", mat_header() + matrix("poses", [3, 4], column_major(pose))
    + matrix("cls_indexes", [1, 1], [5], cls=9, data_type=2, fmt="B") + matrix("factor_depth", [1, 1], [10000], cls=7, data_type=7, fmt="f"))
real = os.path.join(data, "ycbv-original", "data", "000001-meta.mat")
if os.path.isfile(real):
    raw = open(real, "rb").read()
    pos, kept = 128, []
    while pos + 8 <= len(raw):
        t, n = struct.unpack("<II", raw[pos:pos + 8])
        size = 8 + n + ((-n % 8) if t != 15 else 0)
        if n < 4096:
            kept.append(raw[pos:pos + size])
        pos += size
    put("meta_mat", "ycbv_000001_small_vars.mat", raw[:128] + b"".join(kept))

# ---------------- LineMOD gt.yml ----------------
gt = ("0:\n- cam_R_m2c: [0.0963, 0.9940, 0.0510, 0.5733, -0.0135, -0.8192, -0.8136, 0.1081, -0.5712]\n"
      "  cam_t_m2c: [-105.3577, -117.5229, 1014.8497]\n  obj_bb: [244, 150, 44, 58]\n  obj_id: 1\n"
      "1:\n- cam_R_m2c: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n  cam_t_m2c: [0, 0, 1000]\n  obj_bb: [0, 0, 10, 10]\n  obj_id: 2\n"
      "- {cam_R_m2c: [1, 0, 0, 0, 1, 0, 0, 0, 1], cam_t_m2c: [1, 2, 3], obj_bb: [1, 2, 3, 4], obj_id: 9}\n")
put("gt_yml", "gt_small.yml", gt)
put("gt_yml", "anchors.yml", "a: &x [1, 2, 3]\n0:\n- cam_R_m2c: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n  cam_t_m2c: *x\n  obj_bb: [0, 0, 1, 1]\n  obj_id: 1\n")
put("gt_yml", "specials.yml", "0:\n- cam_R_m2c: [.nan, .inf, -.inf, 0x10, 0o7, 1e3, 1_000, +1, -0]\n  cam_t_m2c: [~, null, 3]\n  obj_bb: [0, 0, 1, 1]\n  obj_id: 1\n")

# ---------------- PNG ----------------
def png(w, h, bit_depth, color_type, rows):
    def chunk(t, b):
        return struct.pack(">I", len(b)) + t + b + struct.pack(">I", zlib.crc32(t + b) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", w, h, bit_depth, color_type, 0, 0, 0)
    raw = b"".join(b"\0" + r for r in rows)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")
w, h = 12, 10
put("depth_png", "l16.png", png(w, h, 16, 0, [b"".join(struct.pack(">H", (0 if (u + v) % 5 == 0 else 800 + 13 * u + v)) for u in range(w)) for v in range(h)]))
put("depth_png", "l8.png", png(w, h, 8, 0, [bytes((255 if 3 < u < 9 else 0) for u in range(w)) for v in range(h)]))
put("depth_png", "rgb8.png", png(w, h, 8, 2, [bytes((u * 20) % 256 for u in range(3 * w)) for v in range(h)]))
put("depth_png", "rgba8.png", png(4, 3, 8, 6, [bytes(range(16)) for v in range(3)]))
put("depth_png", "rgb16.png", png(4, 3, 16, 2, [bytes(24) for v in range(3)]))
put("depth_png", "huge_ihdr.png", png(65535, 65535, 16, 0, [b"\0\0"]))
for name in ["000001-label.png", "000001-depth.png"]:
    p = os.path.join(data, "ycbv-original", "data", name)
    if os.path.isfile(p):
        put("depth_png", "ycbv_" + name, open(p, "rb").read())
# ---------------- BOP detections JSON (COCO RLE) ----------------
def rle_counts(w, h, on):
    """Column-major runs, background first (pycocotools rleEncode) of the pixels on(u, v)."""
    counts, cur, run = [], False, 0
    for u in range(w):
        for v in range(h):
            p = on(u, v)
            if p != cur:
                counts.append(run)
                run, cur = 0, p
            run += 1
    counts.append(run)
    return counts
def rle_string(counts):
    """pycocotools rleToString: deltas from the 4th count, 5 bits a char, 0x20 = more, offset 48."""
    s = []
    for i, c in enumerate(counts):
        x = c - counts[i - 2] if i > 2 else c
        while True:
            ch = x & 0x1f
            x >>= 5
            more = (x != -1) if (ch & 0x10) else (x != 0)
            if more:
                ch |= 0x20
            s.append(chr(ch + 48))
            if not more:
                break
    return "".join(s)
def det(scene, im, obj, score, bbox, seg, time=0.25):
    d = {"scene_id": scene, "image_id": im, "category_id": obj, "score": score, "bbox": bbox, "time": time}
    if seg is not None:
        d["segmentation"] = seg
    return d
box = lambda u, v: 300 <= u < 380 and 200 <= v < 264
real = rle_counts(640, 480, box)
small = rle_counts(5, 4, lambda u, v: (u + v) % 3 == 0)
put("detections_json", "real_size.json", json.dumps([
    det(48, 1, 8, 0.97, [300.0, 200.0, 80.0, 64.0], {"size": [480, 640], "counts": rle_string(real)}),
    det(48, 1, 8, 0.5, [0.0, 0.0, 10.0, 10.0], {"size": [480, 640], "counts": real}),
    det(48, 1, 14, 0.8, [10.5, 20.25, 33.0, 41.5], None)]))
put("detections_json", "small.json", json.dumps([
    det(1, 2, 3, 0.1, [0, 0, 5, 4], {"size": [4, 5], "counts": rle_string(small)}),
    det(1, 2, 3, 0.9, [0, 0, 5, 4], {"size": [4, 5], "counts": small}),
    {"scene_id": 2, "im_id": 7, "category_id": 1, "score": 1, "bbox": [1, 1, 2, 2], "segmentation": None}]))
put("detections_json", "hand_4x3.json", '[{"scene_id":0,"image_id":0,"category_id":1,"score":0.5,'
    '"bbox":[0,0,3,4],"segmentation":{"size":[4,3],"counts":"1240O"}}]')
put("detections_json", "big_numbers.json", json.dumps([
    det(4294967295, 0, 1, 1e300, [-1e300, 0, 1e300, 1], {"size": [100, 100], "counts": "0Pm3jn1RSLjm1"})]))
put("detections_json", "empty.json", "[]")

# ---------------- YCB-Video keyframe.txt ----------------
frames = ["%04d/%06d" % (v, f) for v in range(48, 60) for f in (1, 17, 100, 1925)]
put("keyframes", "keyframe_small.txt", "\n".join(frames) + "\n")
put("keyframes", "with_prefix.txt", "data/0048/000001\n\n  0059/001925  \r\n")
put("keyframes", "bad.txt", "0048/000001\n0048-000002\n99999999999/1\n")

# ---------------- checkpoint (first byte: 0 config, 1 weights, 2 objects, 3 state) ----------------
ck = os.path.join(repo, "weights", "synth-lm", "best")
for kind, name in enumerate(["config.json", "weights.safetensors", "objects.json", "state.json"]):
    p = os.path.join(ck, name)
    if os.path.isfile(p):
        put("checkpoint", "shipped_" + name, bytes([kind]) + open(p, "rb").read())
w = os.path.join(ck, "weights.safetensors")
if os.path.isfile(w):
    raw = open(w, "rb").read()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    body = raw[8 + n:]
    # A valid safetensors file with the first 3 tensors only (the loader then names the first
    # missing tensor), so the header is a larger share of the input.
    keep, blob, off = {"__metadata__": header.get("__metadata__", {})}, b"", 0
    for k in [k for k in header if k != "__metadata__"][:3]:
        a, b = header[k]["data_offsets"]
        keep[k] = dict(header[k], data_offsets=[off, off + b - a])
        blob += body[a:b]
        off += b - a
    h = json.dumps(keep).encode()
    h += b" " * (-len(h) % 8)
    put("checkpoint", "weights_3_tensors.safetensors", b"\x01" + struct.pack("<Q", len(h)) + h + blob)
o = os.path.join(ck, "objects.json")
if os.path.isfile(o):
    put("checkpoint", "objects_1.json", b"\x02" + json.dumps(json.load(open(o))[:1]).encode())
PY
for t in ply bop_json meta_mat results_csv depth_png gt_yml detections_json keyframes checkpoint; do
  echo "$t: $(ls "$out/$t" | wc -l) seeds, $(du -sk "$out/$t" | cut -f1) KiB"
done
