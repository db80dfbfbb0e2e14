// Times Recast's solo-mesh navmesh build and Detour's path queries on an OBJ file, for
// side-by-side runs with driveway on the same scenes. Recast & Detour are not part of this
// project: build.sh compiles them from a checkout given on its command line.
//
//   driver MESH.obj [cs ch height radius climb slope_deg queries seed QUERIES_OUT]
//
// Prints one JSON object: load, build and per-stage times (ms), polygon count, and the
// Detour query times (µs) over random pairs of points whose path is complete; the pairs go
// to QUERIES_OUT as `x,y,z x,y,z` lines (driveway's `path --queries` format).
#include <Recast.h>
#include <DetourNavMesh.h>
#include <DetourNavMeshBuilder.h>
#include <DetourNavMeshQuery.h>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

using Clock = std::chrono::steady_clock;
static double ms(Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
}

static unsigned long long rng = 88172645463325252ull;
static float frand() {
    rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17;
    return (rng >> 40) / float(1ull << 24);
}

// A plain OBJ reader: `v` lines and `f` lines (fans, `a/b/c` and negative indices).
static bool load_obj(const char* path, std::vector<float>& v, std::vector<int>& t) {
    FILE* f = fopen(path, "rb");
    if (!f) return false;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    std::vector<char> buf(n + 1);
    if (fread(buf.data(), 1, n, f) != (size_t)n) { fclose(f); return false; }
    fclose(f);
    buf[n] = 0;
    char* p = buf.data();
    std::vector<int> face;
    while (*p) {
        char* line = p;
        while (*p && *p != '\n') p++;
        if (*p) *p++ = 0;
        if (line[0] == 'v' && line[1] == ' ') {
            char* q = line + 2;
            for (int k = 0; k < 3; k++) v.push_back(strtof(q, &q));
        } else if (line[0] == 'f' && line[1] == ' ') {
            face.clear();
            char* q = line + 2;
            while (*q) {
                while (*q == ' ' || *q == '\t' || *q == '\r') q++;
                if (!*q) break;
                long i = strtol(q, &q, 10);
                while (*q && *q != ' ' && *q != '\t') q++;
                int nv = (int)v.size() / 3;
                face.push_back(i < 0 ? nv + (int)i : (int)i - 1);
            }
            for (size_t k = 2; k < face.size(); k++) {
                t.push_back(face[0]); t.push_back(face[k - 1]); t.push_back(face[k]);
            }
        }
    }
    return true;
}

int main(int argc, char** argv) {
    if (argc < 2) { fprintf(stderr, "usage: driver MESH.obj [cs ch height radius climb slope queries seed OUT]\n"); return 2; }
    auto arg = [&](int i, float d) { return argc > i ? (float)atof(argv[i]) : d; };
    float cs = arg(2, 0.1f), ch = arg(3, 0.1f), height = arg(4, 2.0f), radius = arg(5, 0.6f);
    float climb = arg(6, 0.9f), slope = arg(7, 45.0f);
    int nq = (int)arg(8, 256);
    rng ^= (unsigned long long)arg(9, 1) * 0x9e3779b97f4a7c15ull;
    const char* out = argc > 10 ? argv[10] : nullptr;

    auto t0 = Clock::now();
    std::vector<float> verts;
    std::vector<int> tris;
    if (!load_obj(argv[1], verts, tris)) { fprintf(stderr, "cannot read %s\n", argv[1]); return 2; }
    auto t1 = Clock::now();
    int nv = (int)verts.size() / 3, nt = (int)tris.size() / 3;

    rcContext ctx(false);
    rcConfig cfg{};
    cfg.cs = cs; cfg.ch = ch;
    cfg.walkableSlopeAngle = slope;
    cfg.walkableHeight = (int)ceilf(height / ch);
    cfg.walkableClimb = (int)floorf(climb / ch);
    cfg.walkableRadius = (int)ceilf(radius / cs);
    cfg.maxEdgeLen = (int)(12.0f / cs);
    cfg.maxSimplificationError = 1.3f;
    cfg.minRegionArea = 8 * 8;
    cfg.mergeRegionArea = 20 * 20;
    cfg.maxVertsPerPoly = 6;
    cfg.detailSampleDist = cs * 6.0f;
    cfg.detailSampleMaxError = ch * 1.0f;
    rcCalcBounds(verts.data(), nv, cfg.bmin, cfg.bmax);
    rcCalcGridSize(cfg.bmin, cfg.bmax, cfg.cs, &cfg.width, &cfg.height);

    auto b0 = Clock::now();
    rcHeightfield* solid = rcAllocHeightfield();
    rcCreateHeightfield(&ctx, *solid, cfg.width, cfg.height, cfg.bmin, cfg.bmax, cfg.cs, cfg.ch);
    std::vector<unsigned char> areas(nt, 0);
    rcMarkWalkableTriangles(&ctx, cfg.walkableSlopeAngle, verts.data(), nv, tris.data(), nt, areas.data());
    rcRasterizeTriangles(&ctx, verts.data(), nv, tris.data(), areas.data(), nt, *solid, cfg.walkableClimb);
    auto b1 = Clock::now();
    rcFilterLowHangingWalkableObstacles(&ctx, cfg.walkableClimb, *solid);
    rcFilterLedgeSpans(&ctx, cfg.walkableHeight, cfg.walkableClimb, *solid);
    rcFilterWalkableLowHeightSpans(&ctx, cfg.walkableHeight, *solid);
    rcCompactHeightfield* chf = rcAllocCompactHeightfield();
    rcBuildCompactHeightfield(&ctx, cfg.walkableHeight, cfg.walkableClimb, *solid, *chf);
    rcErodeWalkableArea(&ctx, cfg.walkableRadius, *chf);
    rcBuildDistanceField(&ctx, *chf);
    rcBuildRegions(&ctx, *chf, 0, cfg.minRegionArea, cfg.mergeRegionArea);
    auto b2 = Clock::now();
    rcContourSet* cset = rcAllocContourSet();
    rcBuildContours(&ctx, *chf, cfg.maxSimplificationError, cfg.maxEdgeLen, *cset);
    rcPolyMesh* pmesh = rcAllocPolyMesh();
    rcBuildPolyMesh(&ctx, *cset, cfg.maxVertsPerPoly, *pmesh);
    rcPolyMeshDetail* dmesh = rcAllocPolyMeshDetail();
    rcBuildPolyMeshDetail(&ctx, *pmesh, *chf, cfg.detailSampleDist, cfg.detailSampleMaxError, *dmesh);
    auto b3 = Clock::now();
    for (int i = 0; i < pmesh->npolys; i++) pmesh->flags[i] = 1;
    dtNavMeshCreateParams np{};
    np.verts = pmesh->verts; np.vertCount = pmesh->nverts;
    np.polys = pmesh->polys; np.polyAreas = pmesh->areas; np.polyFlags = pmesh->flags;
    np.polyCount = pmesh->npolys; np.nvp = pmesh->nvp;
    np.detailMeshes = dmesh->meshes; np.detailVerts = dmesh->verts;
    np.detailVertsCount = dmesh->nverts; np.detailTris = dmesh->tris;
    np.detailTriCount = dmesh->ntris;
    np.walkableHeight = height; np.walkableRadius = radius; np.walkableClimb = climb;
    rcVcopy(np.bmin, pmesh->bmin); rcVcopy(np.bmax, pmesh->bmax);
    np.cs = cs; np.ch = ch; np.buildBvTree = true;
    unsigned char* data = nullptr;
    int size = 0;
    if (!dtCreateNavMeshData(&np, &data, &size)) { fprintf(stderr, "dtCreateNavMeshData failed (%d polys, %d verts)\n", pmesh->npolys, pmesh->nverts); return 1; }
    dtNavMesh* nav = dtAllocNavMesh();
    nav->init(data, size, DT_TILE_FREE_DATA);
    auto b4 = Clock::now();

    dtNavMeshQuery* q = dtAllocNavMeshQuery();
    q->init(nav, 65535);
    dtQueryFilter filter;
    std::vector<double> us;
    std::vector<double> lens;
    FILE* qf = out ? fopen(out, "w") : nullptr;
    const int MAXP = 4096;
    static dtPolyRef path[MAXP];
    static float straight[MAXP * 3];
    int tries = 0;
    while ((int)us.size() < nq && tries < nq * 50) {
        tries++;
        dtPolyRef sr, er;
        float sp[3], ep[3];
        if (dtStatusFailed(q->findRandomPoint(&filter, frand, &sr, sp))) continue;
        if (dtStatusFailed(q->findRandomPoint(&filter, frand, &er, ep))) continue;
        // Across the floors: the two ends at least 2 m apart in height.
        if (fabsf(sp[1] - ep[1]) < 2.0f) continue;
        auto c0 = Clock::now();
        int npath = 0, ns = 0;
        q->findPath(sr, er, sp, ep, &filter, path, &npath, MAXP);
        bool complete = npath > 0 && path[npath - 1] == er;
        if (complete) q->findStraightPath(sp, ep, path, npath, straight, nullptr, nullptr, &ns, MAXP);
        auto c1 = Clock::now();
        if (!complete || ns < 2) continue;
        double len = 0;
        for (int i = 1; i < ns; i++) {
            float dx = straight[i * 3] - straight[i * 3 - 3], dy = straight[i * 3 + 1] - straight[i * 3 - 2], dz = straight[i * 3 + 2] - straight[i * 3 - 1];
            len += sqrt(dx * dx + dy * dy + dz * dz);
        }
        us.push_back(std::chrono::duration<double, std::micro>(c1 - c0).count());
        lens.push_back(len);
        if (qf) {
            // The pair, Detour's length, then its straight path's corners.
            fprintf(qf, "%.4f,%.4f,%.4f %.4f,%.4f,%.4f %.4f", sp[0], sp[1], sp[2], ep[0], ep[1], ep[2], len);
            for (int i = 0; i < ns; i++) fprintf(qf, " %.4f,%.4f,%.4f", straight[i * 3], straight[i * 3 + 1], straight[i * 3 + 2]);
            fprintf(qf, "\n");
        }
    }
    if (qf) fclose(qf);
    std::vector<double> s = us;
    std::sort(s.begin(), s.end());
    auto pct = [&](double p) { return s.empty() ? 0.0 : s[std::min(s.size() - 1, (size_t)(p * s.size()))]; };
    printf("{\"mesh\": \"%s\", \"triangles\": %d, \"load_ms\": %.2f, \"rasterize_ms\": %.2f, "
           "\"regions_ms\": %.2f, \"polymesh_ms\": %.2f, \"navmesh_ms\": %.2f, \"build_ms\": %.2f, "
           "\"polygons\": %d, \"queries\": %zu, \"query_us_median\": %.1f, \"query_us_p99\": %.1f, \"query_us_max\": %.1f}\n",
           argv[1], nt, ms(t0, t1), ms(b0, b1), ms(b1, b2), ms(b2, b3), ms(b3, b4), ms(b0, b4),
           pmesh->npolys, us.size(), pct(0.5), pct(0.99), s.empty() ? 0.0 : s.back());
    return 0;
}
