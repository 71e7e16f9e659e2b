#include "study.h"

#include "atomic_file.h"
#include "errors.h"
#include "progress.h"
#include "shot.h"
#include "solver.h"
#include "reference_scenes.h"
#include "yaml_reader.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <set>
#include <sstream>

namespace sphfx {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

/// The keys of a study file (the same table-driven reader as shots).
const KeyTable& studyKeyTable() {
    constexpr Affects N = Affects::Nothing;
    static const KeyTable t({
        {"name", KeyKind::Value, "name", "", "the file's stem", N, "cfl_sweep", "the study's name (CSV)"},
        {"scene", KeyKind::Value, "name", "dam_break, hydrostatic, couette", "required", N, "hydrostatic",
         "the reference scene"},
        {"base", KeyKind::Value, "path", "a shot file", "required", N, "", "shot whose fluid 0, solver and spacing are used"},
        {"set", KeyKind::Value, "list of key.path=value", "", "[]", N, "", "overrides for every run"},
        {"vary", KeyKind::Value, "map key.path: [values], or a list of them", "non-empty", "required", N, "",
         "the grid (a list: several grids, one after the other)"},
        {"output", KeyKind::Value, "path", "", "required", N, "", "folder for study.csv and study.png"},
        {"validation", KeyKind::Value, "path", "", "../../tests/data/validation", N, "",
         "Martin & Moyce CSVs (dam_break)"},
    });
    return t;
}


std::string errorMeasure(const std::string& scene) {
    if (scene == "dam_break")
        return "surge front Z(T), T <= 3: RMS relative error, mean of the 3 Martin & Moyce digitisations";
    if (scene == "hydrostatic") return "pressure vs rho0 g d, lower half: RMS relative error";
    return "Couette start-up velocity profile: RMS error / U over layers and 5 times";
}

} // namespace

std::vector<std::vector<std::string>> StudySpec::points() const {
    std::vector<std::vector<std::string>> all;
    for (const Grid& grid : grids) {
        std::vector<std::vector<std::string>> out{{}};
        for (const auto& [key, values] : grid) {
            std::vector<std::vector<std::string>> next;
            for (const auto& p : out)
                for (const auto& v : values) {
                    auto q = p;
                    q.push_back(key + "=" + v);
                    next.push_back(q);
                }
            out = next;
        }
        all.insert(all.end(), out.begin(), out.end());
    }
    return all;
}

std::vector<std::string> StudySpec::variedKeys() const {
    std::vector<std::string> keys;
    for (const Grid& grid : grids)
        for (const auto& kv : grid)
            if (std::find(keys.begin(), keys.end(), kv.first) == keys.end()) keys.push_back(kv.first);
    return keys;
}

StudySpec loadStudy(const fs::path& file) {
    const YAML::Node root = readYamlFile(file, "study");
    YamlReader r(file.string(), studyKeyTable());
    r.checkKnownKeys(root);
    StudySpec s;
    s.file = file;
    const fs::path dir = fs::absolute(file).parent_path();
    s.name = r.string(root, "", "name", file.stem().string());
    s.scene = r.choice(root, "", "scene", "", {"dam_break", "hydrostatic", "couette"}, "scene", true);
    s.baseShot = (dir / r.string(root, "", "base", "", true)).lexically_normal();
    if (!fs::exists(s.baseShot)) r.fail(root["base"], "base", fmt::format("no such shot file ({})", s.baseShot.string()));
    if (const YAML::Node st = r.value(root, "", "set"); st.IsDefined()) {
        if (!st.IsSequence()) r.fail(st, "set", fmt::format("wrong type (got {}, expected a list of key.path=value)", YamlReader::show(st)));
        for (std::size_t i = 0; i < st.size(); ++i) {
            if (!st[i].IsScalar()) r.fail(st[i], fmt::format("set[{}]", i), fmt::format("wrong type (got {}, expected key.path=value)", YamlReader::show(st[i])));
            s.sets.push_back(st[i].Scalar());
        }
    }
    const YAML::Node vary = r.value(root, "", "vary", true);
    auto grid = [&](const YAML::Node& g, const std::string& at) {
        if (!g.IsMap() || g.size() == 0)
            r.fail(g, at, fmt::format("wrong type (got {}, expected a map of key.path: [values, ...]{})",
                                      YamlReader::show(g), at == "vary" ? " or a list of such maps" : ""));
        StudySpec::Grid out;
        for (auto it = g.begin(); it != g.end(); ++it) {
            const std::string key = it->first.Scalar();
            if (!it->second.IsSequence() || it->second.size() == 0)
                r.fail(it->second, at + "." + key, fmt::format("wrong type (got {}, expected a non-empty list of values)", YamlReader::show(it->second)));
            std::vector<std::string> values;
            const YAML::Node seq = it->second;
            for (std::size_t i = 0; i < seq.size(); ++i) values.push_back(flowText(seq[i]));
            out.emplace_back(key, values);
        }
        s.grids.push_back(std::move(out));
    };
    if (vary.IsSequence() && vary.size() > 0)
        for (std::size_t i = 0; i < vary.size(); ++i) grid(vary[i], fmt::format("vary[{}]", i));
    else
        grid(vary, "vary");
    s.outputDir = (dir / r.string(root, "", "output", "", true)).lexically_normal();
    s.validationDir = (dir / r.string(root, "", "validation", "../../tests/data/validation")).lexically_normal();
    r.checkAllUsed(root);
    // Every point must make a valid shot: check them all before running any.
    const auto pts = s.points();
    for (const auto& p : pts) {
        std::vector<std::string> sets = s.sets;
        sets.insert(sets.end(), p.begin(), p.end());
        loadShot(s.baseShot, sets);
    }
    return s;
}

std::string runStudyPoint(const StudySpec& spec, std::size_t k) {
    const auto pts = spec.points();
    if (k >= pts.size()) throw ShotError(fmt::format("--point {}: the study has {} points", k, pts.size()));
    std::vector<std::string> sets = spec.sets;
    sets.insert(sets.end(), pts[k].begin(), pts[k].end());
    const Shot shot = loadShot(spec.baseShot, sets);
    json r;
    r["error_measure"] = errorMeasure(spec.scene);
    auto counts = [&r](const auto& res) {
        r["particles"] = res.particles;
        r["substeps"] = res.substeps;
        r["wall_seconds"] = res.wallSeconds;
    };
    if (spec.scene == "dam_break") {
        DamBreakSetup d;
        d.base = shot.sim;
        d.spacing = shot.sim.particleSpacing;
        const DamBreakResult res = runDamBreak(d);
        double sumShift = 0, sumRaw = 0;
        int n = 0;
        // every digitisation in the folder (mm1952_n2_2_*.csv), in name order
        std::vector<fs::path> files;
        std::error_code ec;
        for (fs::directory_iterator it(spec.validationDir, ec), end; !ec && it != end; it.increment(ec))
            if (it->path().extension() == ".csv" && it->path().filename().string().rfind("mm1952_n2_2_", 0) == 0)
                files.push_back(it->path());
        std::sort(files.begin(), files.end());
        for (const fs::path& f : files) {
            const SeriesTZ exp = readMartinMoyceCsv(f);
            const FitError shifted = compareFront(res.front, exp, 3.0, 0.175), raw = compareFront(res.front, exp, 3.0);
            const std::string tag = f.stem().string().substr(std::string("mm1952_n2_2_").size());
            r["rms_" + tag] = shifted.rms;
            r["max_" + tag] = shifted.max;
            sumShift += shifted.rms;
            sumRaw += raw.rms;
            ++n;
        }
        if (n == 0)
            throw IoError(fmt::format("{}: no Martin & Moyce digitisations (mm1952_n2_2_*.csv) found",
                                      spec.validationDir.string()));
        r["error"] = sumShift / n;
        r["rms_unshifted"] = sumRaw / n;
        r["average_compression"] = res.averageCompression;
        r["largest_compression"] = res.largestCompression;
        r["simulated_seconds"] = res.simulatedSeconds;
        counts(res);
    } else if (spec.scene == "hydrostatic") {
        HydrostaticSetup h;
        h.base = shot.sim;
        const HydrostaticResult res = runHydrostatic(h);
        r["error"] = res.pressureRmsError;
        r["pressure_max"] = res.pressureMaxError;
        r["density_mean"] = res.meanDensityError;
        r["density_max"] = res.maxDensityError;
        r["average_compression"] = res.averageCompression;
        r["largest_compression"] = res.largestCompression;
        r["final_max_speed"] = res.finalMaxSpeed;
        // the signed error of each lower-half layer, bottom first: whether an
        // RMS is one bad layer or a bias of them all
        std::string layers;
        for (const auto& [y, e] : res.layerPressureErrors) layers += fmt::format("{}{:+.4f}", layers.empty() ? "" : " ", e);
        r["layer_pressure_errors"] = layers;
        counts(res);
    } else {
        CouetteSetup c;
        c.base = shot.sim;
        const CouetteResult res = runCouette(c);
        r["error"] = res.rmsError;
        r["max"] = res.maxError;
        counts(res);
    }
    if (!std::isfinite(r["error"].get<double>())) throw SimulationError("error measure is not finite", 0, 0);
    return r.dump();
}

std::vector<bool> paretoFront(const std::vector<double>& t, const std::vector<double>& e) {
    std::vector<bool> front(t.size(), false);
    for (std::size_t i = 0; i < t.size(); ++i) {
        if (!std::isfinite(t[i]) || !std::isfinite(e[i])) continue;
        bool dominated = false;
        for (std::size_t j = 0; j < t.size() && !dominated; ++j)
            dominated = j != i && std::isfinite(t[j]) && std::isfinite(e[j]) && t[j] <= t[i] && e[j] <= e[i] &&
                        (t[j] < t[i] || e[j] < e[i]);
        front[i] = !dominated;
    }
    return front;
}

namespace {
struct ChildResult {
    int status = -1;
    std::string out, err;
    double maxRssBytes = 0;
};

ChildResult runChild(const std::string& self, const fs::path& study, std::size_t point, int threads) {
    const fs::path errFile = fs::temp_directory_path() / fmt::format("sphfx_study_{}_{}.err", ::getpid(), point);
    int fd[2];
    if (::pipe(fd) != 0) throw IoError("cannot create a pipe for a study point");
    const pid_t pid = ::fork();  // before any TBB work in this (parent) process
    if (pid == 0) {
        ::dup2(fd[1], 1);
        ::close(fd[0]);
        ::close(fd[1]);
        std::FILE* e = std::freopen(errFile.c_str(), "w", stderr);
        (void)e;
        const std::string k = std::to_string(point);
        const std::string t = std::to_string(threads);
        if (threads > 0)
            ::execl(self.c_str(), self.c_str(), "study", study.c_str(), "--point", k.c_str(), "--threads", t.c_str(),
                    (char*)nullptr);
        else
            ::execl(self.c_str(), self.c_str(), "study", study.c_str(), "--point", k.c_str(), (char*)nullptr);
        std::_Exit(127);
    }
    ::close(fd[1]);
    ChildResult r;
    char buf[4096];
    for (ssize_t n; (n = ::read(fd[0], buf, sizeof buf)) > 0;) r.out.append(buf, std::size_t(n));
    ::close(fd[0]);
    int st = 0;
    struct rusage ru {};
    ::wait4(pid, &st, 0, &ru);
    r.status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
    r.maxRssBytes = double(ru.ru_maxrss) * 1024.0;  // kilobytes on Linux
    std::ifstream in(errFile);
    std::stringstream ss;
    ss << in.rdbuf();
    r.err = ss.str();
    std::error_code ec;
    fs::remove(errFile, ec);
    return r;
}

std::string csvField(const std::string& s) {
    if (s.find_first_of(",\"\n") == std::string::npos) return s;
    std::string q = "\"";
    for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
    return q + "\"";
}
} // namespace

int runStudy(const StudySpec& spec, const StudyOptions& opt) {
    const auto pts = spec.points();
    fs::create_directories(spec.outputDir);
    std::vector<json> rows;
    std::vector<double> secs, errs;
    Progress progress("study", int(pts.size()), opt.quiet ? Progress::Mode::Quiet : Progress::Mode::Auto);
    int failed = 0;
    for (std::size_t k = 0; k < pts.size(); ++k) {
        const ChildResult c = runChild(opt.self, fs::absolute(spec.file), k, opt.threads);
        json row;
        try {
            row = json::parse(c.out);
        } catch (const std::exception&) {
            row = json::object();
        }
        if (c.status != 0 || !row.contains("error")) {
            ++failed;
            std::string why = c.err;
            while (!why.empty() && (why.back() == '\n' || why.back() == ' ')) why.pop_back();
            const auto nl = why.rfind('\n');
            row["status"] = fmt::format("failed (exit {}): {}", c.status, nl == std::string::npos ? why : why.substr(nl + 1));
            row["error"] = NAN;
            row["wall_seconds"] = NAN;
        } else {
            row["status"] = "ok";
        }
        row["peak_rss_mib"] = c.maxRssBytes / (1024.0 * 1024.0);
        rows.push_back(row);
        secs.push_back(row["wall_seconds"].is_number() ? row["wall_seconds"].get<double>() : NAN);
        errs.push_back(row["error"].is_number() ? row["error"].get<double>() : NAN);
        progress.update(int(k + 1), fmt::format("{} -> {}", fmt::join(pts[k], " "),
                                                row["status"] == "ok" ? fmt::format("error {:.4f}, {:.2f} s", errs.back(), secs.back())
                                                                      : row["status"].get<std::string>()));
    }
    progress.finish();
    const std::vector<bool> front = paretoFront(secs, errs);
    // Columns: settings, fixed measures, then the scene's own measures.
    std::vector<std::string> extra;
    for (const auto& r : rows)
        for (auto it = r.begin(); it != r.end(); ++it) {
            const std::string& key = it.key();
            static const std::set<std::string> fixed{"status", "particles", "substeps", "wall_seconds", "peak_rss_mib",
                                                     "error", "error_measure"};
            if (!fixed.count(key) && std::find(extra.begin(), extra.end(), key) == extra.end()) extra.push_back(key);
        }
    // (appended piecewise: GCC 12 warns falsely on chains of string + string)
    std::string csv = "study,scene";
    auto cell = [&csv](const std::string& v) {
        csv += ',';
        csv += csvField(v);
    };
    const std::vector<std::string> varied = spec.variedKeys();
    for (const auto& key : varied) cell(key);
    csv += ",status,particles,substeps,wall_seconds,peak_rss_mib,error";
    for (const auto& e : extra) cell(e);
    csv += ",pareto,error_measure\n";
    auto num = [](const json& j, const std::string& key) {
        if (j.contains(key) && j[key].is_string()) return j[key].get<std::string>();  // a list of figures
        if (!j.contains(key) || !j[key].is_number()) return std::string();
        return fmt::format("{:.6g}", j[key].get<double>());
    };
    for (std::size_t k = 0; k < rows.size(); ++k) {
        const json& r = rows[k];
        csv += csvField(spec.name);
        cell(spec.scene);
        for (const auto& key : varied) {  // empty where this point's grid does not vary the key
            std::string v;
            for (const auto& s : pts[k])
                if (s.compare(0, key.size() + 1, key + "=") == 0) v = s.substr(key.size() + 1);
            cell(v);
        }
        cell(r["status"].get<std::string>());
        for (const char* key : {"particles", "substeps", "wall_seconds", "peak_rss_mib", "error"}) cell(num(r, key));
        for (const auto& e : extra) cell(num(r, e));
        cell(front[k] ? "1" : "0");
        cell(errorMeasure(spec.scene));
        csv += '\n';
    }
    const fs::path csvPath = spec.outputDir / "study.csv", png = spec.outputDir / "study.png";
    writeTextAtomically(csvPath, csv);
    if (!opt.quiet) fmt::print(stderr, "study: {} point(s), {} failed -> {}\n", rows.size(), failed, csvPath.string());
    // The plot: Debian's python3 + matplotlib (scripts/plot_study.py).
    const fs::path plotter = fs::path(SPHFX_SCRIPTS_DIR) / "plot_study.py";
    const std::string cmd = fmt::format("/usr/bin/python3 '{}' '{}' '{}' > /dev/null 2>&1", plotter.string(),
                                        csvPath.string(), png.string());
    if (std::system(cmd.c_str()) != 0)
        fmt::print(stderr,
                   "warning: no plot: `{}` failed (needs Debian's python3-matplotlib; the CSV is complete)\n", cmd);
    else if (!opt.quiet)
        fmt::print(stderr, "study: plot -> {}\n", png.string());
    return failed;
}

} // namespace sphfx
