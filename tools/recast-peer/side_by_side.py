# Side by side on one corpus scene: Recast's driver and driveway, alternately, twice each,
# then Detour's query pairs answered by `driveway path --queries`. Prints one JSON line.
#   python3 tools/recast-peer/side_by_side.py STYLE CORPUS_DIR DRIVER DRIVEWAY
# (CORPUS_DIR from `driveway factory --style STYLE --out CORPUS_DIR`; DRIVER from build.sh).
import json, subprocess, sys
style, corpus, driver, dw = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]
obj = f"{corpus}/{style}.obj"
agent = ["--vehicle", "worker", "--height", "2.0", "--width", "1.2", "--max-step", "0.9", "--max-slope", "45", "--cell-height", "0.1"]
rec, drv = [], []
for rep in range(2):
    r = json.loads(subprocess.run([driver, obj, "0.1", "0.1", "2.0", "0.6", "0.9", "45", "256", "1", f"{corpus}/{style}.q"], capture_output=True, text=True).stdout)
    rec.append(r)
    s = json.loads(subprocess.run([dw, "surface", obj, "--seed", "3,0,42", "--json"] + agent, capture_output=True, text=True).stdout)
    drv.append(s)
pairs = [l.split()[:3] for l in open(f"{corpus}/{style}.q")]
open(f"{corpus}/{style}.pairs", "w").write("".join(f"{a} {b}\n" for a, b, _ in pairs))
p = json.loads(subprocess.run([dw, "path", obj, "--queries", f"{corpus}/{style}.pairs", "--json"] + agent, capture_output=True, text=True).stdout)
qs = p["queries"]
t = sorted(q["timings_ms"]["query"] * 1000 for q in qs if q["found"])
found = sum(q["found"] for q in qs)
ratio = sorted(q["length_m"] / float(l) for q, (_, _, l) in zip(qs, pairs) if q["found"])
def b(x): return x["timings_ms"]["voxelize"] + x["timings_ms"]["surface"] + x["timings_ms"]["rectangles"]
out = {
  "style": style, "triangles": rec[0]["triangles"],
  "recast_load_ms": [r["load_ms"] for r in rec], "driveway_load_ms": [s["timings_ms"]["load"] for s in drv],
  "recast_build_ms": [r["build_ms"] for r in rec], "recast_rasterize_ms": [r["rasterize_ms"] for r in rec],
  "driveway_build_ms": [round(b(s), 1) for s in drv],
  "driveway_stages": drv[-1]["timings_ms"],
  "polygons": rec[0]["polygons"], "rectangles": drv[0]["rectangles"],
  "detour_us": [rec[0]["query_us_median"], rec[0]["query_us_p99"]],
  "driveway_us": [round(t[len(t)//2], 1), round(t[min(len(t)-1, int(0.99*len(t)))], 1)] if t else None,
  "found": f"{found}/{len(qs)}",
  "length_ratio_median_max": [round(ratio[len(ratio)//2], 4), round(ratio[-1], 4)] if ratio else None,
}
print(json.dumps(out))
