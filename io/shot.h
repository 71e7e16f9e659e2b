/// @file shot.h
/// @brief A shot file (YAML) parsed and validated into plain parameters.
///
/// Every key is checked before any work starts: unknown keys, wrong types,
/// out-of-range values and missing files throw ShotError naming the file,
/// line, column and key path. `--set key.path=value` overrides go through the
/// same validation (their errors name the override instead of a line).
/// Relative paths resolve against the shot file's folder.
#pragma once

#include "key_table.h"
#include "mesh_import.h"
#include "sim_params.h"

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace sphfx {

struct ShotOutputs {
    std::string particles = "cache/particles.$F4.vdb";  ///< per-frame particle cache pattern
    std::string log = "logs/sim.jsonl";                 ///< JSON-lines frame log
    std::string mesh = "surface/surface.$F4.obj";       ///< per-frame surface mesh
    std::string volume = "surface/surface.$F4.vdb";     ///< per-frame density + level set
    std::string surfaceLog = "logs/surface.jsonl";
    std::string preview = "preview/preview.$F4.png";    ///< per-frame preview image
    std::string previewLog = "logs/preview.jsonl";
    std::string points;  ///< per-frame PLY point cloud pattern; empty: none
};

/// The `preview:` block, resolved.
struct ShotPreview {
    int width = 960, height = 540;
    enum class Source { Auto, Surface, Particles } source = Source::Auto;
    float speedMax = 1;  ///< [m/s], drawn red; default sqrt(2 |g| H)
    bool hasPosition = false, hasTarget = false;
    std::array<float, 3> position{0, 0, 0}, target{0, 0, 0};
    float fovDegrees = 40;
};

/// The `surface:` block, resolved (defaults from the particle spacing s).
struct ShotSurface {
    bool anisotropic = false; ///< surface.method: metaball (false) or anisotropic
    float voxelSize = 0;      ///< default 0.5 s
    float kernelRadius = 0;   ///< default 2 s
    float iso = 0;            ///< 0 = the face-calibrated default (surfacer.h)
    int smoothing = 0;        ///< Gaussian passes on the level set
    bool preserveVolume = true;  ///< smoothing keeps the volume
    float offset = 0;         ///< [m] grow (> 0) or shrink (< 0) the surface
    double minComponentVolume = 0;  ///< [m^3] drop closed pieces enclosing less
    bool velocity = false;    ///< write a `vel` grid
    bool separateFluids = true;  ///< several fluids: a mesh and a volume per fluid
    float anisotropySmoothing = 0;     ///< lambda (anisotropic only)
    float anisotropyMaxStretch = 4;    ///< k_r (anisotropic only)
    int anisotropyMinNeighbours = 6;   ///< N_eps (anisotropic only)
};

/// What the shot reader learnt about one mesh (the frame log records it).
struct ShotMeshInfo {
    std::string key;      ///< e.g. "colliders[0].mesh"
    std::string file;     ///< absolute path
    std::string fileHash; ///< xxHash64 of its bytes
    /// xxHash64 of the geometry as imported and placed (vertices, then
    /// triangles): the key's value, so a re-export that changes only
    /// comments, timestamps, normals or materials leaves the caches valid.
    std::string geometryHash;
    std::size_t triangles = 0, degenerateDropped = 0, boundaryEdges = 0, nonManifoldEdges = 0;
    bool closed = false, reversed = false;
    double volume = 0;
    /// The mesh's level set (colliders, fills), built on first use; its
    /// build time and bytes once built (LazyMeshLevelSet::info). Null when
    /// no part of the mesh is within reach of the domain.
    std::shared_ptr<const class LazyMeshLevelSet> field;
    std::string where;          ///< "shot.yaml:22:11" of the key, for refusals
    bool clipped = false;       ///< the level set covers only the part within reach of the domain
    std::size_t trianglesInReach = 0;
    double areaInReach = 0;     ///< [m^2] of surface the level set is built around
    MeshTransform placement;    ///< as the shot places it (previews import it again)
    int collider = -1;          ///< index into sim.scene.colliders, if it is one
};

struct Shot {
    std::filesystem::path file;        ///< the shot file as given
    std::filesystem::path outputDir;   ///< absolute output folder
    std::string framesText;            ///< as written, for messages
    std::vector<int> frames;           ///< sorted, unique; first = time 0
    SimParams sim;
    ShotSurface surface;
    ShotPreview preview;
    ShotOutputs outputs;
    std::vector<std::string> warnings;    ///< shown by every command, logged by the sim stage
    std::vector<ShotMeshInfo> meshes;
    /// Per emitter of sim.scene.emitters, where it is written
    /// ("shot.yaml:12:9: fluids[0].emitters[0]"): run-time warnings name it.
    std::vector<std::string> emitterWhere;
    /// Every key of the table (shot_keys.cpp) that this shot's blocks read,
    /// with its resolved value (defaults included; mesh files with their
    /// content hash), in reading order: the stage hashes are made of these.
    std::vector<KeyValue> keys;
    /// Every concrete key path the reader asked for, given or not (tests walk
    /// the key table with it).
    std::vector<std::string> keysAsked;
    /// "path=value" lines of the keys that affect `a`.
    std::string keysText(Affects a) const;

    int firstFrame() const { return frames.front(); }
    int lastFrame() const { return frames.back(); }
    /// Simulated time of a frame: the first frame is the initial state.
    double frameTime(int frame) const { return (frame - firstFrame()) / sim.fps; }
    std::filesystem::path particlePath(int frame) const;
    std::filesystem::path logPath() const;
    /// What the surfacing stage writes a mesh and a volume for, per frame:
    /// one part ("") for the whole fluid, or with several fluids and
    /// surface.separate_fluids one per fluid, named after it.
    std::vector<std::string> surfaceParts() const;
    /// A part's file: `outputs.mesh` / `outputs.volume` with the part's name
    /// and a dot put before the frame token (surface.$F4.obj ->
    /// surface.oil.0007.obj: the frame number stays last, as sequence
    /// loaders want).
    std::filesystem::path meshPath(int frame, const std::string& part = "") const;
    std::filesystem::path volumePath(int frame, const std::string& part = "") const;
    std::filesystem::path surfaceLogPath() const;
    std::filesystem::path previewPath(int frame) const;
    /// The frame's PLY point cloud (`outputs.points`), or empty when the
    /// shot asks for none.
    std::filesystem::path pointsPath(int frame) const;
    std::filesystem::path previewLogPath() const;
};

/// The part of the domain the default preview camera frames, the floor
/// covers and preview.speed_max's default falls over: the domain, unless
/// what the shot puts in it reaches across less than a third of its
/// diagonal (a splash in a large open domain) — fluid sources, emitters with
/// the ballistic paths of their streams, colliders over the shot: then the
/// bounds of those, extended along gravity to the domain's wall (fluid
/// falls), grown by a quarter of their largest extent (at least 4
/// spacings), within the domain. Needs the frames and the simulation
/// parameters only (the shot reader calls it for the speed default).
Box3 previewStage(const Shot& shot);
/// previewStage is not the whole domain.
bool stagedInDomain(const Shot& shot, const Box3& stage);

/// Domain faces (bit 0..5: x-, x+, y-, y+, z-, z+) as the shot writes
/// them: "[x-, x+, z-, z+]"; axes (bit 0..2) "[x, z]".
std::string faceList(uint8_t faces);
std::string axisList(uint8_t axes);

/// Load and validate. `overrides` are "key.path=value" strings; a path
/// component may be a list index or, for `fluids`, a fluid name.
Shot loadShot(const std::filesystem::path& file, const std::vector<std::string>& overrides = {});

/// Same, from YAML text (tests); `displayName` is used in messages and
/// `baseDir` for relative paths.
Shot loadShotFromString(const std::string& yaml, const std::string& displayName,
                        const std::filesystem::path& baseDir,
                        const std::vector<std::string>& overrides = {});

} // namespace sphfx
