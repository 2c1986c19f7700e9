// advice_blocks._core: the C++ side of the Python package. Thin by design (as pydrake's and
// MuJoCo's bindings): it converts between numpy arrays and the libraries' types and calls the
// episode layer; it holds no logic. Errors keep their messages: std::invalid_argument arrives as
// ValueError, std::runtime_error and std::logic_error as RuntimeError. The GIL is released during
// loading, prediction, physics and rendering.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <malloc.h>

#include <cstring>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "blocks/agent/convert.h"
#include "blocks/agent/corpus_stats.h"
#include "blocks/agent/environment.h"
#include "blocks/agent/episode.h"
#include "blocks/agent/models.h"
#include "blocks/agent/evaluate.h"
#include "blocks/agent/predictions.h"
#include "blocks/learn/data.h"
#include "blocks/render/renderer.h"
#include "blocks/sim/render_scene.h"
#include "blocks/sim/simulator.h"
#include "media/episode_images.h"
#include "experiments/gate.h"

namespace py = pybind11;

namespace blocks::python {

namespace {

using Points = py::array_t<double, py::array::c_style | py::array::forcecast>;
using learn::Quantity;

// (n, 3) float64 from points.
py::array_t<double> ToArray(const std::vector<Eigen::Vector3d>& points) {
  py::array_t<double> a({static_cast<py::ssize_t>(points.size()), static_cast<py::ssize_t>(3)});
  auto m = a.mutable_unchecked<2>();
  for (size_t i = 0; i < points.size(); ++i)
    for (int d = 0; d < 3; ++d) m(static_cast<py::ssize_t>(i), d) = points[i](d);
  return a;
}

py::array_t<double> ToArray(const Eigen::Vector3d& p) {
  py::array_t<double> a(3);
  auto m = a.mutable_unchecked<1>();
  for (int d = 0; d < 3; ++d) m(d) = p(d);
  return a;
}

py::array_t<double> BoardArray(const learn::World& w) {
  std::vector<Eigen::Vector3d> points;
  for (int k = 0; k < w.num_blocks; ++k) points.push_back(w.xyz.col(k));
  return ToArray(points);
}

std::vector<Eigen::Vector3d> FromArray(const Points& a, const char* what) {
  if (a.ndim() != 2 || a.shape(1) != 3)
    throw std::invalid_argument(std::string(what) + " must be an (n, 3) array of metres, not of shape " +
                                py::str(py::tuple(py::cast(std::vector<py::ssize_t>(a.shape(), a.shape() + a.ndim())))).cast<std::string>());
  std::vector<Eigen::Vector3d> out;
  const auto m = a.unchecked<2>();
  for (py::ssize_t i = 0; i < a.shape(0); ++i) out.emplace_back(m(i, 0), m(i, 1), m(i, 2));
  return out;
}

Eigen::Vector3d PointFrom(const Points& a, const char* what) {
  if (a.size() != 3) throw std::invalid_argument(std::string(what) + " must be three numbers x, y, z (metres)");
  const double* d = a.data();
  const Eigen::Vector3d p(d[0], d[1], d[2]);
  if (!p.allFinite() || p.cwiseAbs().maxCoeff() > agent::kMaxPredictionMagnitude)
    throw std::invalid_argument(std::string(what) + " (" + std::to_string(p.x()) + ", " + std::to_string(p.y()) + ", " +
                                std::to_string(p.z()) + ") is not a point on the table (finite, within 100 m)");
  return p;
}

learn::World BoardFrom(const Points& a) { return agent::WorldFromPoints(FromArray(a, "board")); }

// An RGBA image as (H, W, 3) uint8, copied once (no PNG round trip).
py::array_t<uint8_t> ImageArray(const render::Image& im) {
  py::array_t<uint8_t> a({static_cast<py::ssize_t>(im.height), static_cast<py::ssize_t>(im.width), static_cast<py::ssize_t>(3)});
  render::ToRgb(im, a.mutable_data());
  return a;
}

render::RenderOptions ImageOptions(const std::string& view, int size) {
  if (view != "top" && view != "perspective") throw std::invalid_argument("view '" + view + "': top or perspective");
  render::RenderOptions o;
  o.width = o.height = size;
  o.view = view == "top" ? render::View::kTop : render::View::kPerspective;
  return o;
}

// render(): an offscreen GL context costs ~15 ms to make, so contexts are kept and lent, one per
// thread rendering at once (safe from any thread). Kept to the end of the process on purpose: a
// context destroyed during the interpreter's shutdown could outlive the GL library.
class RendererLease {
 public:
  RendererLease() {
    std::lock_guard<std::mutex> lock(Mutex());
    if (!Free().empty()) {
      renderer_ = Free().back();
      Free().pop_back();
    }
    if (renderer_ == nullptr) renderer_ = new render::Renderer();
  }
  ~RendererLease() {
    std::lock_guard<std::mutex> lock(Mutex());
    Free().push_back(renderer_);
  }
  RendererLease(const RendererLease&) = delete;
  RendererLease& operator=(const RendererLease&) = delete;
  render::Renderer& get() { return *renderer_; }

 private:
  static std::mutex& Mutex() {
    static auto* m = new std::mutex;
    return *m;
  }
  static std::vector<render::Renderer*>& Free() {
    static auto* v = new std::vector<render::Renderer*>;
    return *v;
  }
  render::Renderer* renderer_ = nullptr;
};

// A plan and whose it is (recorded with the move).
struct Plan {
  agent::MovePlan plan;
  std::string models;  // the model directory; "" for given points
  agent::InstructionWords words;  // the instruction's words the models know (plans of models)
};

py::dict CoordinateDict(const agent::CoordinatePlan& c) {
  py::list steps;
  for (const auto& s : c.steps) {
    py::dict d;
    d["text"] = s.advice.text();
    d["kind"] = agent::AdviceKindName(s.advice.kind());
    d["origin"] = agent::AdviceOriginName(s.advice.given.origin);
    d["network"] = ToArray(s.network);
    d["point"] = ToArray(s.point);
    d["followed"] = s.followed;
    d["moved"] = s.moved;
    if (s.advice.reading) {
      d["read_as"] = s.advice.reading->Summary();
      d["ignored"] = s.advice.reading->ignored;
      d["grounded_as"] = s.advice.grounded_text;
    }
    steps.append(d);
  }
  py::dict d;
  d["point"] = ToArray(c.point());
  d["network"] = ToArray(c.network());
  d["unadvised"] = ToArray(c.unadvised.prediction);
  d["advice"] = steps;
  return d;
}

py::dict ExampleDict(const learn::Split& split, int i) {
  if (i < 0 || i >= static_cast<int>(split.examples.size()))
    throw py::index_error("index " + std::to_string(i) + " outside the " + split.name + " split (0.." +
                          std::to_string(split.examples.size() - 1) + ")");
  const learn::Example& ex = split.examples[static_cast<size_t>(i)];
  py::dict d;
  d["split"] = split.name;
  d["index"] = i;
  d["board"] = BoardArray(ex.world);
  d["instruction"] = ex.instruction;
  d["source"] = ToArray(ex.source);
  d["target"] = ToArray(ex.target);
  d["moved_block"] = ex.moved_block;
  d["task"] = ex.task;
  d["move"] = ex.move;
  return d;
}

// The environment with what it draws with.
struct Env {
  std::shared_ptr<const learn::Split> split;
  std::unique_ptr<agent::Environment> env;
  std::unique_ptr<render::Renderer> renderer;  // only with images
  render::RenderOptions image_options;
};

py::object BoardImage(Env& e, const sim::WorldModel& model, const sim::WorldState& state) {
  if (!e.renderer) return py::none();
  render::Image im;
  {
    py::gil_scoped_release release;
    im = tools::RenderBoard(*e.renderer, model, state, e.image_options);
  }
  return ImageArray(im);
}

// The corpus: its folder, splits and statistics.
void BindCorpus(py::module_& m) {
  m.def("find_data_dir", [](std::optional<std::string> flag) {
    return learn::FindDataDir(flag ? std::optional<std::filesystem::path>(*flag) : std::nullopt).string();
  }, py::arg("data_dir") = py::none());

  py::class_<learn::Split, std::shared_ptr<learn::Split>>(m, "Split")
      .def_property_readonly("name", [](const learn::Split& s) { return s.name; })
      .def_property_readonly("file", [](const learn::Split& s) { return s.file.string(); })
      .def_property_readonly("checksum", [](const learn::Split& s) { return s.checksum; })
      .def("__len__", [](const learn::Split& s) { return s.examples.size(); })
      .def("example", &ExampleDict, py::arg("index"))
      .def_property_readonly("moves", [](const learn::Split& s) { return s.moves; })
      .def_property_readonly("num_tasks", [](const learn::Split& s) { return s.tasks.size(); })
      .def("gold", [](const learn::Split& s) {
        std::vector<Eigen::Vector3d> src, tgt;
        for (const auto& ex : s.examples) {
          src.push_back(ex.source);
          tgt.push_back(ex.target);
        }
        return py::make_tuple(ToArray(src), ToArray(tgt));
      });

  m.def("load_split", [](const std::string& dir, const std::string& name, bool verify) {
    py::gil_scoped_release release;
    return std::make_shared<learn::Split>(learn::LoadSplit(dir, name, verify ? learn::Verify::kChecksums : learn::Verify::kSkip));
  }, py::arg("data_dir"), py::arg("split"), py::arg("verify") = true);

  m.def("corpus_stats", [](const learn::Split& train, const learn::Split& dev, const learn::Split& test, int min_count) {
    std::string text;
    {
      py::gil_scoped_release release;
      text = agent::CorpusStats(train, dev, test, min_count).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
    }
    return text;
  });
}

// A planned move, and one made of given points.
void BindPlans(py::module_& m) {
  py::class_<Plan>(m, "Plan", "A planned move: where to grasp and where to put the block (metres), with the advice applied")
      .def_property_readonly("source", [](const Plan& p) { return ToArray(p.plan.source.point()); })
      .def_property_readonly("target", [](const Plan& p) { return ToArray(p.plan.target.point()); })
      .def_property_readonly("grasp", [](const Plan& p) { return ToArray(p.plan.source.GraspPoint()); })
      .def_property_readonly("models", [](const Plan& p) { return p.models; })
      .def_property_readonly("known_words", [](const Plan& p) { return py::make_tuple(p.words.known, p.words.words); },
                             "(known, words): how many of the instruction's words the models know")
      .def("coordinate", [](const Plan& p, const std::string& q) { return CoordinateDict(p.plan.of(learn::ParseQuantity(q))); },
           py::arg("which"));

  m.def("point_plan", [](const Points& source, const Points& target, std::optional<Points> grasp) {
    return Plan{agent::PointPlan(PointFrom(source, "source"), PointFrom(target, "target"),
                                 grasp ? std::optional<Eigen::Vector3d>(PointFrom(*grasp, "grasp")) : std::nullopt),
                "", {}};
  }, py::arg("source"), py::arg("target"), py::arg("grasp") = py::none());
}

// Model folders: loading, predicting and advising.
void BindModels(py::module_& m) {
  py::class_<agent::ModelSet, std::shared_ptr<agent::ModelSet>>(m, "ModelSet")
      .def_static("load", [](const std::string& dir, const std::string& regions, const std::string& advisor,
                             const std::string& corrective, int threads, bool allow_unfinished) {
        agent::LoadOptions o;
        o.allow_unfinished = allow_unfinished;
        o.regions_dir = regions;
        o.advisor_dir = advisor;
        o.corrective_file = corrective;
        if (threads < 1 || threads > 64) throw std::invalid_argument("threads " + std::to_string(threads) + ": 1..64");
        o.threads = threads;
        py::gil_scoped_release release;
        return std::make_shared<agent::ModelSet>(agent::ModelSet::Load(dir, o));
      }, py::arg("dir"), py::arg("regions") = "", py::arg("advisor") = "", py::arg("corrective") = "", py::arg("threads") = 1,
         py::arg("allow_unfinished") = false)
      .def_property_readonly("dir", [](const agent::ModelSet& s) { return s.dir().string(); })
      .def_property_readonly("name", &agent::ModelSet::name)
      .def_property_readonly("advice", [](const agent::ModelSet& s) { return learn::AdviceProtocolName(s.advice()); })
      .def_property_readonly("takes_advice", &agent::ModelSet::TakesAdvice)
      .def_property_readonly("fingerprint", &agent::ModelSet::Fingerprint)
      .def_property_readonly("unfinished", &agent::ModelSet::unfinished)
      .def_property_readonly("ensemble_size", &agent::ModelSet::ensemble_size)
      .def("plan", [](const agent::ModelSet& s, const Points& board, const std::string& instruction,
                      const std::vector<std::pair<std::string, std::string>>& advice, bool follow, bool allow_unknown_words) {
        const learn::World world = BoardFrom(board);
        std::vector<agent::GivenAdvice> given;
        for (const auto& [text, about] : advice) {
          agent::GivenAdvice g;
          g.text.text = text;
          g.text.kind = agent::KindOfText(text);
          if (!about.empty() && about != "auto") g.about = learn::ParseQuantity(about);
          given.push_back(g);
        }
        agent::FollowSettings f;
        f.enabled = follow;
        py::gil_scoped_release release;
        const agent::InstructionWords words = agent::CheckInstructionWords(s, instruction, allow_unknown_words);
        return Plan{agent::PlanGiven(s, world, instruction, given, f), s.dir().string(), words};
      }, py::arg("board"), py::arg("instruction"), py::arg("advice") = std::vector<std::pair<std::string, std::string>>{},
         py::arg("follow") = true, py::arg("allow_unknown_words") = false)
      .def("predict_split", [](const agent::ModelSet& s, const learn::Split& split, const std::string& protocol, bool follow,
                               uint64_t seed) {
        std::vector<const learn::Example*> exs;
        for (const auto& ex : split.examples) exs.push_back(&ex);
        std::vector<Eigen::Vector3d> points[2];
        agent::PairRun run;  // the one way a pair is run (agent::PlanPair), as `eval` and `table` run it
        run.protocol = agent::ParseProtocol(protocol);
        run.follow = agent::FollowFor(run.protocol, s, !follow);
        if (seed < 1) throw std::invalid_argument("seed " + std::to_string(seed) + ": run seeds start at 1");
        run.seed = seed;
        {
          py::gil_scoped_release release;
          const agent::PairPlans plans = agent::PlanPair(s, exs, run);
          for (const auto q : learn::kQuantities)
            for (const auto& p : plans.of(q)) points[static_cast<int>(q)].push_back(p.point());
        }
        return py::make_tuple(ToArray(points[0]), ToArray(points[1]));
      }, py::arg("split"), py::arg("protocol") = "none", py::arg("follow") = true, py::arg("seed") = 1)
      .def("ground", [](const agent::ModelSet& s, const std::string& text, const Points& points) {
        const std::vector<Eigen::Vector3d> p = FromArray(points, "points");
        agent::GroundedPoints g;
        {
          py::gil_scoped_release release;
          g = agent::GroundAt(s, text, p);
        }
        py::dict d;
        d["kind"] = agent::AdviceKindName(g.kind);
        d["note"] = g.note;
        d["read_as"] = g.reading.Summary();
        d["ignored"] = g.reading.ignored;
        if (g.kind == agent::AdviceKind::kRestrictive)
          d["inside"] = py::array_t<double>(static_cast<py::ssize_t>(g.inside.size()), g.inside.data());
        else
          d["corrected"] = ToArray(g.corrected);
        return d;
      }, py::arg("advice"), py::arg("points"));
}

// The environment of recorded moves and whole tasks.
void BindEnvironment(py::module_& m) {
  py::class_<Env>(m, "Environment")
      .def(py::init([](std::shared_ptr<const learn::Split> split, bool whole_task, int instruction_set, bool images,
                       const std::string& view, int size) {
        auto e = std::make_unique<Env>();
        agent::EnvironmentOptions o;
        o.whole_task = whole_task;
        o.instruction_set = instruction_set;
        e->split = split;
        e->env = std::make_unique<agent::Environment>(*split, o);
        if (images) {
          e->image_options = ImageOptions(view, size);
          e->renderer = std::make_unique<render::Renderer>();
        }
        return e;
      }), py::arg("split"), py::arg("whole_task") = false, py::arg("instruction_set") = 0, py::arg("images") = false,
          py::arg("view") = "top", py::arg("size") = 256)
      .def("reset", [](Env& e, int index) {
        agent::EnvObservation o;
        {
          py::gil_scoped_release release;
          o = e.env->Reset(index);
        }
        py::dict d;
        d["board"] = BoardArray(o.board);
        d["instruction"] = o.instruction;
        if (e.renderer) {
          const std::vector<sim::Vec3> positions = agent::ToSimPositions(o.board);
          d["image"] = BoardImage(e, sim::WorldModel{}, sim::StateFromPositions(positions));
        }
        return d;
      }, py::arg("index"))
      .def("current", [](const Env& e) {
        const learn::Example& ex = e.env->Current();
        py::dict d;
        d["index"] = e.env->CurrentIndex();
        d["task"] = ex.task;
        d["move"] = ex.move;
        d["source"] = ToArray(ex.source);
        d["target"] = ToArray(ex.target);
        d["moved_block"] = ex.moved_block;
        return d;
      })
      .def("step", [](Env& e, const Plan& plan) {
        agent::EnvStep s;
        std::string record;
        {
          py::gil_scoped_release release;
          s = e.env->Step(plan.plan, plan.models);
          record = agent::ToJson(s.record).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
        }
        py::dict d;
        d["board"] = BoardArray(s.observation.board);
        d["instruction"] = s.observation.instruction;
        d["reward"] = s.reward;
        d["terminated"] = s.terminated;
        d["record"] = record;
        d["drift"] = s.drift;
        if (e.renderer) d["image"] = BoardImage(e, s.world_model, s.after);
        return d;
      }, py::arg("plan"));

  // blocks compare and its gate (tools/gate.h): the result's JSON, as --json writes it.
}

// The regression gate of `blocks compare`.
void BindCompare(py::module_& m) {
  m.def("compare", [](const std::string& base, const std::string& fresh, bool fail_if_worse, const std::vector<std::string>& figures,
                      std::optional<double> margin, std::optional<double> success_margin, const std::string& model_base,
                      const std::string& model_fresh, int draws, uint64_t seed) {
    tools::CompareRequest q;
    q.base = base;
    q.fresh = fresh;
    q.fail_if_worse = fail_if_worse;
    for (const std::string& f : figures) q.figures.push_back(tools::ParseFigure(f));
    q.margin_blocks = margin;
    q.success_margin_points = success_margin;
    q.model_base = model_base;
    q.model_fresh = model_fresh;
    if (draws < 2000 || draws > 1000000) throw std::invalid_argument("draws " + std::to_string(draws) + ": 2000..1000000");
    q.draws = draws;
    q.seed = seed;
    py::gil_scoped_release release;
    return tools::CompareFiles(q).json.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  }, py::arg("base"), py::arg("new"), py::arg("fail_if_worse") = false, py::arg("figures") = std::vector<std::string>{},
     py::arg("margin") = std::nullopt, py::arg("success_margin") = std::nullopt, py::arg("model_base") = "",
     py::arg("model_new") = "", py::arg("draws") = 2000, py::arg("seed") = 1);
}

// Drawing boards and reading and writing PNG files.
void BindImages(py::module_& m) {
  m.def("render_board", [](const Points& board, const std::string& view, int size) {
    const learn::World w = BoardFrom(board);
    const render::RenderOptions o = ImageOptions(view, size);
    render::Image im;
    {
      py::gil_scoped_release release;
      RendererLease renderer;
      im = tools::RenderBoard(renderer.get(), sim::WorldModel{}, sim::StateFromPositions(agent::ToSimPositions(w)), o);
    }
    return ImageArray(im);
  }, py::arg("board"), py::arg("view") = "top", py::arg("size") = 512);

  // PNG files, for saving observation images (and the hand-over benchmark's comparison).
  m.def("write_png", [](const py::array_t<uint8_t, py::array::c_style | py::array::forcecast>& rgb, const std::string& file) {
    if (rgb.ndim() != 3 || rgb.shape(2) != 3) throw std::invalid_argument("an image is an (H, W, 3) uint8 array");
    render::Image im;
    im.height = static_cast<int>(rgb.shape(0));
    im.width = static_cast<int>(rgb.shape(1));
    im.rgba.resize(static_cast<size_t>(im.width) * static_cast<size_t>(im.height) * 4, 255);
    const uint8_t* in = rgb.data();
    for (size_t i = 0; i < static_cast<size_t>(im.width) * static_cast<size_t>(im.height); ++i)
      std::memcpy(&im.rgba[4 * i], in + 3 * i, 3);
    py::gil_scoped_release release;
    render::WritePng(file, im, {});
  }, py::arg("image"), py::arg("file"));
  m.def("read_png", [](const std::string& file) {
    render::Image im;
    {
      py::gil_scoped_release release;
      im = render::ReadPng(file);
    }
    return ImageArray(im);
  }, py::arg("file"));
}

}  // namespace

PYBIND11_MODULE(_core, m) {
  m.doc() = "advice-blocks: the C++ core (use the advice_blocks package)";
  // As the program does (tools/cli/main.cpp): large Eigen buffers stay in the heap instead of
  // fresh mmap()s, whose page faults cost ~20% of prediction time. Process-wide (glibc's malloc).
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);

  BindCorpus(m);
  BindPlans(m);
  BindModels(m);
  BindEnvironment(m);
  BindCompare(m);
  BindImages(m);
}

}  // namespace blocks::python
