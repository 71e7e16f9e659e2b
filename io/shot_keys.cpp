#include "shot_keys.h"

#include "solver.h"

#include <fmt/format.h>

namespace sphfx {

namespace {

constexpr KeyKind B = KeyKind::Block, L = KeyKind::List, V = KeyKind::Value;
constexpr Affects Sim = Affects::Simulation, Surf = Affects::Surface, Names = Affects::OutputNames,
                  None = Affects::Nothing, Prev = Affects::Preview;

std::vector<KeySpec> buildShotKeys() {
    std::vector<KeySpec> k;
    auto add = [&](std::string path, KeyKind kind, std::string type, std::string range, std::string dflt, Affects a,
                   std::string example, std::string meaning) {
        k.push_back({std::move(path), kind, std::move(type), std::move(range), std::move(dflt), a, std::move(example),
                     std::move(meaning)});
    };
    auto block = [&](std::string path, KeyKind kind, std::string meaning, std::string dflt = "") {
        add(std::move(path), kind, kind == L ? "list" : "map", "", std::move(dflt), Sim, "", std::move(meaning));
    };
    // A mesh placement (sources, emitters, colliders share it).
    auto transform = [&](const std::string& at, const std::string& translate, const std::string& rotate,
                         const std::string& scale) {
        block(at + ".transform", B, "placement of the mesh: translate, rotate, scale (applied scale, rotate, translate)");
        add(at + ".transform.translate", V, "[x, y, z]", "", "[0, 0, 0]", Sim, translate, "offset [m]");
        add(at + ".transform.rotate", V, "[x, y, z]", "", "[0, 0, 0]", Sim, rotate,
            "rotation [degrees], X then Y then Z");
        add(at + ".transform.scale", V, "number or [x, y, z]", "non-zero", "1", Sim, scale,
            "scale factors (negative mirrors; faces stay outward)");
    };

    add("frames", V, "frame range", "e.g. 1-48, 1-48x2, 5,7,9-12", "required", Sim, "2-6",
        "frames of the shot; the first is the initial state (t = 0; after solver.preroll if set). Only the first frame decides the trajectory: "
        "growing or shrinking the range keeps every frame already made");
    add("fps", V, "number", "(0, 10000]", "24", Sim, "30", "frames per second; frame f is at t = (f - first)/fps");
    add("output", V, "path", "non-empty", "required", Names, "other", "output folder, relative to the shot file");
    block("domain", B, "the tank: box walls, free slip unless listed in no_slip", "required");
    add("domain.min", V, "[x, y, z]", "< max", "required", Sim, "[-0.1, 0, 0]", "lower corner [m]");
    add("domain.max", V, "[x, y, z]", "> min", "required", Sim, "[1.1, 1, 0.5]", "upper corner [m]");
    add("domain.open", V, "list of faces", "x-, x+, y-, y+, z-, z+", "[]", Sim, "[y+]",
        "faces fluid leaves through (removed and counted)");
    add("domain.periodic", V, "list of axes", "x, y, z; extent >= 2 h", "[]", Sim, "[z]", "axes that wrap");
    add("domain.no_slip", V, "list of faces", "walls only", "[]", Sim, "[y-, x-]", "sticky walls");
    add("domain.wall_velocity", V, "map face: [x, y, z]", "no_slip faces, in their plane", "{}", Sim,
        "{y-: [0.1, 0, 0]}", "a no-slip wall sliding in its plane [m/s]");
    add("gravity", V, "[x, y, z]", "", "[0, -9.81, 0]", Sim, "[0, -9.8, 0]", "[m/s^2], Y up as in Houdini");
    add("particle_spacing", V, "number", "> 0", "required", Sim, "0.025", "lattice spacing s [m]");

    block("solver", B, "time stepping and the SPH scheme");
    {
        std::string lines;
        for (const auto& m : solverMethods()) lines += fmt::format("{}{}: {}", lines.empty() ? "" : "; ", m.name, m.summary);
        add("solver.method", V, "name", solverMethodNames(), "wcsph", Sim, "dfsph", "the solver (" + lines + ")");
    }
    add("solver.cfl", V, "number", "(0, 1]", "0.4 (wcsph), 0.1 (dfsph)", Sim, "0.3",
        "wcsph: dt <= cfl h / (c + |v|max); dfsph: dt <= cfl h / |v|max and <= cfl h / sqrt(max p/rho)");
    add("solver.max_substeps", V, "integer", "[1, 1e8]", "20000", Sim, "30000",
        "substeps per frame before the frame fails (or is stretched)");
    add("solver.max_substeps_policy", V, "name", "error, stretch", "error", Sim, "stretch",
        "error: the frame fails past max_substeps; stretch: steps are lengthened and counted in the log");
    add("solver.preroll", V, "number", "[0, 1e5]", "0", Sim, "2",
        "seconds simulated before the first frame, so that the first frame (t = 0) is the fluid after them, not the "
        "filled lattice (a pool settled before the shot); emitters and keyframes keep their frames (an emitter "
        "starting at the first frame waits for it, a motion holds its first key before it)");
    add("solver.kernel_ratio", V, "number", "[1.5, 4]", "2", Sim, "2.5",
        "h / s (below 1.5 a lattice particle has at most its 6 face neighbours: h = s gave NaN in the first frames)");
    add("solver.restitution", V, "number", "[0, 1]", "0", Sim, "0.5", "normal restitution at the domain walls");
    add("solver.wall_ghosts", V, "boolean", "", "true", Sim, "false", "mirror particles behind the walls");
    add("solver.negative_pressure", V, "name", "clamp, allow", "clamp", Sim, "allow",
        "wcsph: clamp: p >= 0 (no surface clumping); allow: the seed's p = k (rho - rho0)");
    k.back().needs = "solver.method=wcsph";
    add("solver.force_factor", V, "number", "(0, 1]", "0.25", Sim, "0.1", "dt <= force_factor sqrt(h / |a|max)");
    add("solver.viscous_factor", V, "number", "(0, 1]", "0.5", Sim, "0.3", "dt <= viscous_factor h^2 / (15 nu)");
    add("solver.artificial_viscosity", V, "number", "[0, 1]", "0.05", Sim, "0.1", "wcsph: Monaghan's alpha");
    k.back().needs = "solver.method=wcsph";
    // DFSPH's own keys (sim/dfsph.h): errors under wcsph, as wcsph's under dfsph.
    struct MethodKey {
        const char *name, *type, *range, *dflt, *example, *meaning;
    };
    for (const MethodKey& m : std::initializer_list<MethodKey>{
             {"max_density_error", "number", "(0, 0.1]", "0.0005", "0.001",
              "the density solve stops at this average compression, mean of max(rho/rho0 - 1, 0) (0.0005 = 0.05 %)"},
             {"max_divergence_error", "number", "(0, 0.1]", "0.001", "0.002",
              "the divergence solve stops when the average compression rate would compress this much in one step"},
             {"min_density_iterations", "integer", "[0, max_density_iterations]", "2", "1",
              "Jacobi iterations of the density solve at least"},
             {"max_density_iterations", "integer", "[1, 100000]", "100", "200",
              "at most (a solve stopped there is counted in the log as unconverged)"},
             {"min_divergence_iterations", "integer", "[0, max_divergence_iterations]", "1", "0",
              "Jacobi iterations of the divergence solve at least"},
             {"max_divergence_iterations", "integer", "[1, 100000]", "100", "50", "at most"},
             {"max_dt", "number", "(0, 1]", "0.005", "0.002", "longest substep [s]"},
             {"xsph", "number", "[0, 1]", "0.05", "0.1",
              "XSPH velocity smoothing per substep (damps the lattice mode neither solve sees; README)"},
         }) {
        add(std::string("solver.") + m.name, V, m.type, m.range, m.dflt, Sim, m.example,
            std::string("dfsph: ") + m.meaning);
        k.back().needs = "solver.method=dfsph";
    }
    add("solver.collider_boundary", V, "boolean", "", "true", Sim, "false",
        "mesh colliders add their solid to density and pressure (false: they only push particles out)");

    block("fluids", L, "one or more fluids (at most 255)", "required");
    add("fluids[].name", V, "name", "unique", "fluid<i>", None, "sea", "for --set fluids.NAME.key and messages");
    add("fluids[].rest_density", V, "number", "> 0", "required", Sim, "998", "rho0 [kg/m^3]");
    add("fluids[].viscosity", V, "number", ">= 0", "required", Sim, "0.01", "dynamic viscosity mu [Pa s]");
    add("fluids[].stiffness", V, "number", "> 0", "required (wcsph)", Sim, "2000",
        "wcsph: k of p = k (rho - rho0) [m^2/s^2] (sound speed sqrt(k))");
    k.back().needs = "solver.method=wcsph";
    block("fluids[].sources", L, "fluid present at t = 0: each item one of box, sphere, mesh");
    block("fluids[].sources[].box", B, "a box filled on the lattice, centred");
    add("fluids[].sources[].box.min", V, "[x, y, z]", "inside the domain", "required", Sim, "[0.1, 0.1, 0.15]",
        "lower corner [m]");
    add("fluids[].sources[].box.max", V, "[x, y, z]", "inside the domain", "required", Sim, "[0.3, 0.3, 0.35]",
        "upper corner [m]");
    block("fluids[].sources[].sphere", B, "a ball filled on the domain lattice");
    add("fluids[].sources[].sphere.center", V, "[x, y, z]", "", "required", Sim, "[0.6, 0.5, 0.25]", "[m]");
    add("fluids[].sources[].sphere.radius", V, "number", "> 0", "required", Sim, "0.12", "[m]");
    block("fluids[].sources[].mesh", B, "a closed mesh filled on the domain lattice up to a level");
    add("fluids[].sources[].mesh.file", V, "mesh file", "any format assimp reads", "required", Sim, "paddle.obj",
        "the mesh (the hash of its imported geometry is part of the key's value)");
    transform("fluids[].sources[].mesh", "[0.7, 0.1, 0.15]", "[0, 10, 0]", "0.15");
    add("fluids[].sources[].mesh.level", V, "number", "[0, 1]", "1", Sim, "0.5",
        "fill up to this fraction of the mesh's height");
    add("fluids[].sources[].mesh.height", V, "number", "", "", Sim, "0.2", "fill up to this y [m] (instead of level)");
    add("fluids[].sources[].mesh.winding_number", V, "boolean", "", "false", Sim, "true",
        "fill where the generalised winding number exceeds 1/2 (open meshes)");

    block("fluids[].emitters", L, "fluid emitted during the shot");
    add("fluids[].emitters[].shape", V, "name", "disc, box, mesh", "required", Sim,
        "{shape: box, box: {min: [0.1, 0.8, 0.1], max: [0.2, 0.9, 0.2]}, rate: 100}",
        "decides which of center/normal/radius, box, mesh/transform are read");
    k.back().decidesBlock = true;
    add("fluids[].emitters[].center", V, "[x, y, z]", "", "required (disc)", Sim, "[0.5, 0.85, 0.25]", "disc centre [m]");
    add("fluids[].emitters[].normal", V, "[x, y, z]", "non-zero", "[0, 1, 0] (disc)", Sim, "[0, -1, 0.1]",
        "disc normal (normalised)");
    add("fluids[].emitters[].radius", V, "number", "> 0", "required (disc)", Sim, "0.04", "disc radius [m]");
    block("fluids[].emitters[].box", B, "the emitting box (shape box)");
    add("fluids[].emitters[].box.min", V, "[x, y, z]", "", "required", Sim, "[0.1, 0.75, 0.1]", "lower corner [m]");
    add("fluids[].emitters[].box.max", V, "[x, y, z]", "", "required", Sim, "[0.25, 0.9, 0.2]", "upper corner [m]");
    add("fluids[].emitters[].mesh", V, "mesh file", "any format assimp reads", "required (mesh)", Sim, "paddle.obj",
        "particles are born on its surface, area-weighted");
    transform("fluids[].emitters[]", "[0.8, 0.75, 0.2]", "[0, 0, 45]", "0.12");
    add("fluids[].emitters[].rate", V, "number", "[0, 1e12]", "required", Sim, "200", "[particles/s]");
    add("fluids[].emitters[].velocity", V, "[x, y, z]", "", "[0, 0, 0]", Sim, "[0, -2, 0]", "[m/s]");
    add("fluids[].emitters[].jitter", V, "number", ">= 0", "0", Sim, "0.1", "random velocity added [m/s]");
    add("fluids[].emitters[].lifetime", V, "number", ">= 0", "0", Sim, "1.5", "[s], 0 = forever");
    add("fluids[].emitters[].start_frame", V, "number", "", "first frame", Sim, "3", "first frame it emits at");
    add("fluids[].emitters[].end_frame", V, "number", "> start_frame", "never", Sim, "5", "frame it stops at");
    add("fluids[].emitters[].seed", V, "integer", ">= 0", "1", Sim, "7",
        "random seed (positions, shifts along a disc's stream, jitter)");

    block("colliders", L, "triangle meshes the fluid cannot enter");
    add("colliders[].name", V, "name", "", "collider<i>", None, "board", "for messages");
    add("colliders[].mesh", V, "mesh file", "any format assimp reads", "required", Sim, "paddle.obj",
        "the collider (the hash of its imported geometry is part of the key's value)");
    transform("colliders[]", "[0.45, 0.4, 0.2]", "[0, 0, 30]", "0.12");
    block("colliders[].motion", B, "keyframed rigid motion");
    add("colliders[].motion.pivot", V, "[x, y, z]", "", "[0, 0, 0]", Sim, "[0.45, 0.45, 0.25]", "rotation centre [m]");
    add("colliders[].motion.translate", V, "[x, y, z] or keyframes", "", "[0, 0, 0]", Sim, "[0.1, 0, 0]", "[m]");
    add("colliders[].motion.rotate", V, "[x, y, z] or keyframes", "", "[0, 0, 0]", Sim,
        "[{frame: 1, value: [0, 0, 0]}, {frame: 6, value: [0, 90, 0]}]", "[degrees] about the pivot");
    add("colliders[].restitution", V, "number", "[0, 1]", "0", Sim, "0.5", "normal velocity kept, reversed");
    add("colliders[].friction", V, "number", ">= 0", "0", Sim, "0.3", "Coulomb friction");
    add("colliders[].voxel_size", V, "number", "(0, s]", "0.5 s", Sim, "0.008", "level-set voxel [m]");
    add("colliders[].swept", V, "boolean", "", "true", Sim, "false",
        "true: test each substep's whole path; false: its end point only (cheaper, leaks through thin walls)");

    block("forces", L, "forces besides gravity");
    add("forces[].type", V, "name", "acceleration, wind, vortex", "required", Sim,
        "{type: vortex, center: [0.5, 0.5, 0.25], axis: [0, 1, 0], strength: 2, radius: 0.3}",
        "decides which keys below are read");
    k.back().decidesBlock = true;
    add("forces[].value", V, "[x, y, z] or keyframes", "", "required (acceleration)", Sim, "[1, 0, 0]",
        "uniform acceleration [m/s^2]");
    add("forces[].velocity", V, "[x, y, z] or keyframes", "", "required (wind)", Sim, "[2, 0, 0]", "air velocity [m/s]");
    add("forces[].drag", V, "number or keyframes", "", "required (wind)", Sim, "1", "pull towards the air [1/s]");
    block("forces[].turbulence", B, "divergence-free (ABC-flow) turbulence of the wind");
    add("forces[].turbulence.amplitude", V, "number", ">= 0", "required", Sim, "0.3", "[m/s]");
    add("forces[].turbulence.scale", V, "number", "> 0", "required", Sim, "0.3", "length scale [m]");
    add("forces[].turbulence.period", V, "number", "> 0", "1", Sim, "2", "[s]");
    add("forces[].center", V, "[x, y, z]", "", "required (vortex)", Sim, "[0.4, 0.5, 0.25]", "[m]");
    add("forces[].axis", V, "[x, y, z]", "non-zero", "[0, 1, 0]", Sim, "[1, 0, 0]", "vortex axis (normalised)");
    add("forces[].strength", V, "number or keyframes", "", "required (vortex)", Sim, "2",
        "tangential acceleration [m/s^2]");
    add("forces[].radius", V, "number", "> 0", "required (vortex)", Sim, "0.3",
        "full strength within it, fading to 0 at twice it [m]");
    add("forces[].inward", V, "number", "", "0", Sim, "0.5", "inward acceleration (spiral) [m/s^2]");
    add("forces[].lift", V, "number", "", "0", Sim, "0.5", "acceleration along the axis [m/s^2]");

    block("surface", B, "surfacing of the particle caches");
    add("surface.method", V, "name", "metaball, anisotropic", "metaball", Surf, "anisotropic",
        "metaball: isotropic kernels; anisotropic: Yu & Turk 2013 ellipsoids (flatter free surfaces; README)");
    add("surface.anisotropy_smoothing", V, "number", "[0, 1]", "0", Surf, "0.05",
        "anisotropic: lambda, share of each kernel centre's move to its neighbours' mean (paper 0.9; README)");
    k.back().needs = "surface.method=anisotropic";
    add("surface.anisotropy_max_stretch", V, "number", "[1, 16]", "4", Surf, "3",
        "anisotropic: k_r, largest ratio of a kernel's axes (paper 4)");
    k.back().needs = "surface.method=anisotropic";
    add("surface.anisotropy_min_neighbours", V, "integer", "[0, 10000]", "6", Surf, "25",
        "anisotropic: N_eps, fewer neighbours within 2 kernel_radius make a small sphere (paper 25; README)");
    k.back().needs = "surface.method=anisotropic";
    add("surface.voxel_size", V, "number", "> 0", "0.5 s", Surf, "0.008", "[m]");
    add("surface.kernel_radius", V, "number", "[voxel_size, 64 voxels]", "2 s", Surf, "0.05", "metaball radius R [m]");
    add("surface.iso", V, "number", "(0, 1)", "face-calibrated", Surf, "0.5", "iso value of the field");
    add("surface.smoothing", V, "integer", "[0, 100]", "0", Surf, "2", "Gaussian passes on the level set");
    add("surface.preserve_volume", V, "boolean", "", "true", Surf, "false",
        "after smoothing, move the surface out until it holds its unsmoothed volume again");
    add("surface.offset", V, "number", "[-4, 4] kernel_radius", "0", Surf, "0.002",
        "then grow (> 0) or shrink (< 0) the surface by this distance [m]");
    add("surface.min_component_volume", V, "number", ">= 0", "0", Surf, "1e-7",
        "then drop every closed piece of surface enclosing less (stray drops) [m^3]; 0 keeps all");
    add("surface.velocity", V, "boolean", "", "false", Surf, "true",
        "write a `vel` grid and, with a .ply mesh, every vertex's velocity (vx vy vz)");
    add("surface.separate_fluids", V, "boolean", "", "true", Surf, "false",
        "several fluids: a mesh and a volume per fluid, its name before the frame number "
        "(surface.oil.0007.obj); false: one surface of all");

    block("preview", B, "`sphfx preview`: one PNG per frame, a contact sheet, an mp4 with ffmpeg");
    add("preview.resolution", V, "[width, height]", "even, 64-8192", "[960, 540]", Prev, "[640, 360]",
        "image size [pixels]");
    add("preview.source", V, "name", "auto, surface, particles", "auto", Prev, "particles",
        "auto: the surface where it is up to date, else the particles (coloured by speed)");
    add("preview.speed_max", V, "number", "> 0", "sqrt(2 g H)", Prev, "3",
        "speed drawn red [m/s]; default: free fall over the height H the preview frames (the domain's, or the shot's stage in a much larger domain)");
    block("preview.camera", B, "default: framed on the domain (or the shot's stage in a much larger domain: README, Previews) from the front, above");
    add("preview.camera.position", V, "[x, y, z]", "", "framed on the stage", Prev, "[2, 1, 3]", "eye [m]");
    add("preview.camera.target", V, "[x, y, z]", "", "the stage's centre", Prev, "[0.3, 0.1, 0]", "looked at [m]");
    add("preview.camera.fov", V, "number", "(1, 170)", "40", Prev, "60", "vertical field of view [degrees]");

    block("outputs", B, "file names, relative to output; $F4, $F, #### are the frame");
    add("outputs.particles", V, "pattern", "with a frame token", "cache/particles.$F4.vdb", Names,
        "cache/p.$F4.vdb", "particle cache per frame");
    add("outputs.mesh", V, "pattern", "with a frame token; .obj or .ply", "surface/surface.$F4.obj", Names,
        "surface/m.$F4.ply", "surface mesh per frame (PLY also carries vertex velocity)");
    add("outputs.volume", V, "pattern", "with a frame token", "surface/surface.$F4.vdb", Names, "surface/v.$F4.vdb",
        "density fog and level set per frame");
    add("outputs.preview", V, "pattern", "with a frame token; .png", "preview/preview.$F4.png", Names,
        "preview/p.$F4.png", "preview image per frame (contact sheet and mp4 beside it)");
    add("outputs.points", V, "pattern", "with a frame token; .ply", "none", Names, "points/points.$F4.ply",
        "every particle per frame as a PLY point cloud (x y z vx vy vz density pressure id ...), written by the "
        "surfacing stage: Blender imports it, where it cannot read the cache's VDB points");
    add("outputs.log", V, "path", "", "logs/sim.jsonl", None, "logs/other.jsonl", "simulation log (JSON lines)");
    add("outputs.surface_log", V, "path", "", "logs/surface.jsonl", None, "logs/s2.jsonl", "surfacing log");
    add("outputs.preview_log", V, "path", "", "logs/preview.jsonl", None, "logs/p2.jsonl", "preview log");
    return k;
}

std::string cell(std::string s) {
    for (std::size_t i = 0; (i = s.find('|', i)) != std::string::npos; i += 2) s.replace(i, 1, "\\|");
    return s;
}

} // namespace

const KeyTable& shotKeyTable() {
    static const KeyTable table(buildShotKeys());
    return table;
}

std::string keyTableMarkdown(const KeyTable& table) {
    std::string out = "| key | type | range | default | affects | example | meaning |\n|---|---|---|---|---|---|---|\n";
    for (const auto& k : table.keys()) {
        const bool leaf = k.kind == KeyKind::Value;
        out += fmt::format("| `{}` | {} | {} | {} | {} | {} | {} |\n", cell(k.path), cell(k.type), cell(k.range),
                           cell(k.dflt), leaf ? affectsName(k.affects) : "", k.example.empty() ? std::string()
                           : k.needs.empty() ? fmt::format("`{}`", cell(k.example))
                                             : fmt::format("`{}` (with `{}`)", cell(k.example), cell(k.needs)),
                           cell(k.meaning));
    }
    return out;
}

} // namespace sphfx
