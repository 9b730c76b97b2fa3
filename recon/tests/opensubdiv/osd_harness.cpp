// Reference harness for nodus-recon's Catmull-Clark: refines an OBJ control mesh with the
// system OpenSubdiv (Debian libosd-dev) through its public API only and prints every level's
// points and faces, then the limit positions and tangents of the last level, in double
// precision. Driven by recon/tests/opensubdiv.rs; build with the Makefile beside it.
//
// Usage: osd_harness IN.obj LEVELS edge-and-corner|edge-only
//
// Input: `v x y z`, `f a b c ...` (1-based, `a/b/c` parts allowed) and the tags
// `t crease 2k/{1|k}/0 v0 v1 ... s...` and `t corner k/{1|k}/0 v... s...`.
//
// Output (text, one record per line):
//   level K NUM_VERTICES NUM_FACES
//   v X Y Z              (NUM_VERTICES lines, level-K vertex order)
//   f N I0 ... I(N-1)    (NUM_FACES lines, 0-based)
//   ... for K = 0 .. LEVELS, then
//   limit NUM_VERTICES
//   l PX PY PZ T1X T1Y T1Z T2X T2Y T2Z   (limit of each level-LEVELS vertex)

#include <opensubdiv/far/primvarRefiner.h>
#include <opensubdiv/far/topologyDescriptor.h>
#include <opensubdiv/far/topologyRefinerFactory.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

using namespace OpenSubdiv;

namespace {

struct Point {
    double p[3];
    void Clear(void * = 0) { p[0] = p[1] = p[2] = 0.0; }
    void AddWithWeight(Point const & src, double w) {
        p[0] += w * src.p[0];
        p[1] += w * src.p[1];
        p[2] += w * src.p[2];
    }
};

struct Mesh {
    std::vector<Point> points;
    std::vector<int> faceSizes, faceVerts;
    std::vector<int> creasePairs, corners;
    std::vector<float> creaseWeights, cornerWeights;
};

bool parseTag(std::istringstream & in, Mesh & mesh) {
    std::string name, counts;
    in >> name >> counts;
    int ni = 0, nf = 0, ns = 0;
    if (std::sscanf(counts.c_str(), "%d/%d/%d", &ni, &nf, &ns) != 3) return false;
    std::vector<int> ints(ni);
    std::vector<float> floats(nf);
    for (int & i : ints) in >> i;
    for (float & f : floats) in >> f;
    if (!in) return false;
    auto value = [&](int i) { return floats.size() == 1 ? floats[0] : floats[i]; };
    if (name == "crease") {
        for (int j = 0; j + 1 < ni; j += 2) {
            mesh.creasePairs.push_back(ints[j]);
            mesh.creasePairs.push_back(ints[j + 1]);
            mesh.creaseWeights.push_back(value(j / 2));
        }
    } else if (name == "corner") {
        for (int j = 0; j < ni; ++j) {
            mesh.corners.push_back(ints[j]);
            mesh.cornerWeights.push_back(value(j));
        }
    }
    // interpolateboundary is given on the command line.
    return true;
}

bool readObj(char const * path, Mesh & mesh) {
    std::ifstream file(path);
    if (!file) return false;
    std::string line;
    while (std::getline(file, line)) {
        std::istringstream in(line);
        std::string key;
        if (!(in >> key)) continue;
        if (key == "v") {
            Point p;
            in >> p.p[0] >> p.p[1] >> p.p[2];
            if (!in) return false;
            mesh.points.push_back(p);
        } else if (key == "f") {
            std::string word;
            int n = 0;
            while (in >> word) {
                mesh.faceVerts.push_back(std::atoi(word.c_str()) - 1);
                ++n;
            }
            mesh.faceSizes.push_back(n);
        } else if (key == "t") {
            if (!parseTag(in, mesh)) return false;
        }
    }
    return true;
}

void printLevel(Far::TopologyRefiner const & refiner, int k, std::vector<Point> const & pts) {
    Far::TopologyLevel const & level = refiner.GetLevel(k);
    std::printf("level %d %d %d\n", k, level.GetNumVertices(), level.GetNumFaces());
    for (Point const & p : pts) std::printf("v %.17g %.17g %.17g\n", p.p[0], p.p[1], p.p[2]);
    for (int f = 0; f < level.GetNumFaces(); ++f) {
        Far::ConstIndexArray fv = level.GetFaceVertices(f);
        std::printf("f %d", fv.size());
        for (int i = 0; i < fv.size(); ++i) std::printf(" %d", fv[i]);
        std::printf("\n");
    }
}

}  // namespace

int main(int argc, char ** argv) {
    if (argc != 4) {
        std::fprintf(stderr, "usage: %s IN.obj LEVELS edge-and-corner|edge-only\n", argv[0]);
        return 2;
    }
    Mesh mesh;
    if (!readObj(argv[1], mesh)) {
        std::fprintf(stderr, "cannot read %s\n", argv[1]);
        return 1;
    }
    int levels = std::atoi(argv[2]);

    Sdc::Options sdc;
    if (std::strcmp(argv[3], "edge-only") == 0) {
        sdc.SetVtxBoundaryInterpolation(Sdc::Options::VTX_BOUNDARY_EDGE_ONLY);
    } else if (std::strcmp(argv[3], "edge-and-corner") == 0) {
        sdc.SetVtxBoundaryInterpolation(Sdc::Options::VTX_BOUNDARY_EDGE_AND_CORNER);
    } else {
        std::fprintf(stderr, "unknown boundary mode %s\n", argv[3]);
        return 2;
    }
    sdc.SetCreasingMethod(Sdc::Options::CREASE_UNIFORM);
    sdc.SetTriangleSubdivision(Sdc::Options::TRI_SUB_CATMARK);

    Far::TopologyDescriptor desc;
    desc.numVertices = (int)mesh.points.size();
    desc.numFaces = (int)mesh.faceSizes.size();
    desc.numVertsPerFace = mesh.faceSizes.data();
    desc.vertIndicesPerFace = mesh.faceVerts.data();
    desc.numCreases = (int)mesh.creaseWeights.size();
    desc.creaseVertexIndexPairs = mesh.creasePairs.data();
    desc.creaseWeights = mesh.creaseWeights.data();
    desc.numCorners = (int)mesh.cornerWeights.size();
    desc.cornerVertexIndices = mesh.corners.data();
    desc.cornerWeights = mesh.cornerWeights.data();

    typedef Far::TopologyRefinerFactory<Far::TopologyDescriptor> Factory;
    Far::TopologyRefiner * refiner = Factory::Create(
        desc, Factory::Options(Sdc::SCHEME_CATMARK, sdc));
    if (!refiner) {
        std::fprintf(stderr, "OpenSubdiv rejected the mesh\n");
        return 1;
    }
    Far::TopologyRefiner::UniformOptions uniform(levels);
    uniform.fullTopologyInLastLevel = true;
    refiner->RefineUniform(uniform);

    Far::PrimvarRefinerReal<double> primvar(*refiner);
    std::vector<Point> current = mesh.points;
    printLevel(*refiner, 0, current);
    for (int k = 1; k <= levels; ++k) {
        std::vector<Point> next(refiner->GetLevel(k).GetNumVertices());
        primvar.Interpolate(k, current, next);
        printLevel(*refiner, k, next);
        current.swap(next);
    }

    std::vector<Point> pos(current.size()), tan1(current.size()), tan2(current.size());
    primvar.Limit(current, pos, tan1, tan2);
    std::printf("limit %d\n", (int)pos.size());
    for (size_t i = 0; i < pos.size(); ++i) {
        std::printf("l %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n",
                    pos[i].p[0], pos[i].p[1], pos[i].p[2],
                    tan1[i].p[0], tan1[i].p[1], tan1[i].p[2],
                    tan2[i].p[0], tan2[i].p[1], tan2[i].p[2]);
    }
    delete refiner;
    return 0;
}
