// `import tulip`: the library's scan I/O, projections, Upsampler and metrics
// for Python, NumPy in and out.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <nlohmann/json.hpp>
#include <mutex>
#include <optional>

#include "eval/metrics.h"
#include "eval/summary.h"
#include "infer/shipped_models.h"
#include "infer/upsampler.h"
#include "lidar/formats/capture.h"
#include "lidar/formats/spinning.h"
#include "lidar/projection.h"
#include "lidar/rings.h"
#include "lidar/scan_io.h"
#include "util/error.h"

namespace py = pybind11;
using namespace tulip;

namespace {

using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;

// A cloud as an N x C float32 array: x y z intensity [ring] [time].
py::array_t<float> cloud_to_array(const PointCloud& c) {
  const size_t cols = 4 + c.has_ring() + c.has_time();
  py::array_t<float> a(std::vector<py::ssize_t>{py::ssize_t(c.size()), py::ssize_t(cols)});
  float* out = a.mutable_data();
  for (size_t i = 0; i < c.size(); ++i) {
    float* row = out + i * cols;
    row[0] = c.points[i].x, row[1] = c.points[i].y, row[2] = c.points[i].z, row[3] = c.points[i].intensity;
    size_t k = 4;
    if (c.has_ring()) row[k++] = float(c.ring[i]);
    if (c.has_time()) row[k++] = c.time[i];
  }
  return a;
}

// N x 3 (x y z), N x 4 (+ intensity), N x 5 (+ ring), N x 6 (+ time).
PointCloud array_to_cloud(const FloatArray& a) {
  if (a.ndim() != 2 || a.shape(1) < 3 || a.shape(1) > 6)
    throw UsageError("points must be an N x 3..6 array (x y z [intensity] [ring] [time])");
  const size_t n = size_t(a.shape(0)), cols = size_t(a.shape(1));
  PointCloud c;
  c.points.resize(n);
  c.has_intensity = cols >= 4;
  if (cols >= 5) c.ring.resize(n);
  if (cols >= 6) c.time.resize(n);
  const float* in = a.data();
  for (size_t i = 0; i < n; ++i) {
    const float* row = in + i * cols;
    c.points[i] = {row[0], row[1], row[2], cols >= 4 ? row[3] : 0.f};
    if (cols >= 5) c.ring[i] = int(row[4]);
    if (cols >= 6) c.time[i] = row[5];
  }
  return c;
}

py::array_t<float> image_to_array(const RangeImage& im) {
  py::array_t<float> a(std::vector<py::ssize_t>{im.rows, im.cols, 2});
  float* out = a.mutable_data();
  for (size_t i = 0; i < im.size(); ++i) out[2 * i] = im.range[i], out[2 * i + 1] = im.intensity[i];
  return a;
}

// H x W (range) or H x W x 2 (range, intensity), metres.
RangeImage array_to_image(const FloatArray& a) {
  if (!(a.ndim() == 2 || (a.ndim() == 3 && a.shape(2) == 2)))
    throw UsageError("a range image must be an H x W or H x W x 2 array (metres)");
  RangeImage im(int(a.shape(0)), int(a.shape(1)));
  const float* in = a.data();
  const size_t step = a.ndim() == 3 ? 2 : 1;
  for (size_t i = 0; i < im.size(); ++i) {
    im.range[i] = in[i * step];
    if (step == 2) im.intensity[i] = in[i * step + 1];
  }
  return im;
}

py::object json_to_python(const nlohmann::json& j) { return py::module_::import("json").attr("loads")(j.dump()); }

// Between network calls, with the GIL: Ctrl-C (or any Python signal
// handler that raises) ends a long call there instead of after it.
void check_signals() {
  py::gil_scoped_acquire gil;
  if (PyErr_CheckSignals() != 0) throw py::error_already_set();
}

class PyUpsampler {
 public:
  PyUpsampler(const std::optional<std::string>& checkpoint, const std::string& profile, int mc, int mc_batch,
              std::optional<float> threshold, uint64_t seed, const std::string& device, const std::string& precision,
              const std::optional<std::pair<int, int>>& high) {
    UpsamplerOptions o;
    if (high) o.rows = high->first, o.cols = high->second;
    o.checkpoint = checkpoint.value_or("");
    o.profile = profile;
    o.mc_passes = mc;
    o.mc_batch = mc_batch;
    o.threshold = threshold.value_or(-1.f);
    o.seed = seed;
    o.device = device;
    o.precision = parse_precision(precision);
    o.before_call = check_signals;
    up_ = std::make_unique<Upsampler>(o);
  }

  py::object upsample(const FloatArray& input, bool return_image, bool return_sigma) {
    if (return_sigma && up_->options().mc_passes == 0) throw UsageError("return_sigma needs mc > 0");
    const bool is_image = input.ndim() == 3 || (input.ndim() == 2 && input.shape(1) > 6);
    UpsampleResult r;
    if (is_image) {
      const RangeImage im = array_to_image(input);
      py::gil_scoped_release free;
      r = up_->upsample(im);
    } else {
      const PointCloud scan = array_to_cloud(input);
      py::gil_scoped_release free;
      r = up_->upsample(scan);
    }
    py::array_t<float> cloud = cloud_to_array(r.cloud);
    if (!return_image && !return_sigma) return std::move(cloud);
    py::tuple out(1 + return_image + return_sigma);
    size_t k = 0;
    out[k++] = cloud;
    if (return_image) out[k++] = image_to_array(r.image);
    if (return_sigma) {
      const SensorProfile& p = up_->high_profile();
      py::array_t<float> s(std::vector<py::ssize_t>{p.rows, p.cols});
      std::copy(r.sigma.begin(), r.sigma.end(), s.mutable_data());
      out[k++] = s;
    }
    return std::move(out);
  }

  std::string checkpoint() const { return up_->options().checkpoint; }
  std::string model() const { return up_->model_name(); }
  py::tuple input_shape() const { return py::make_tuple(up_->low_profile().rows, up_->low_profile().cols); }
  py::tuple output_shape() const { return py::make_tuple(up_->high_profile().rows, up_->high_profile().cols); }

 private:
  std::unique_ptr<Upsampler> up_;
};

py::object metrics(const FloatArray& gt, const FloatArray& pred, const std::string& profile_name,
                   const std::string& protocol, int factor, int mc) {
  const RangeImage g = array_to_image(gt), p = array_to_image(pred);
  if (g.rows != p.rows || g.cols != p.cols) throw UsageError("gt and pred differ in shape");
  const SensorProfile profile = resolve_profile(profile_name, g.rows, g.cols);
  if (profile.rows != g.rows || profile.cols != g.cols || profile.row_stride != 1)
    throw UsageError("a " + std::to_string(g.rows) + " x " + std::to_string(g.cols) +
                     " image is not a full-resolution image of profile " + profile_name);
  std::vector<float> gn(g.range), pn(p.range);
  for (float& v : gn) v /= profile.max_range;
  for (float& v : pn) v /= profile.max_range;
  FrameMetrics m;
  {
    py::gil_scoped_release free;
    m = evaluate_frame(gn.data(), pn.data(), profile, factor, protocol_from_name(protocol), mc > 0);
  }
  return json_to_python(to_json(m));
}

// Scan files in and out.
void bind_files(py::module_& m) {
  m.def(
      "read_scan", [](const std::string& path, const std::string& fields) {
        return cloud_to_array(read_scan(path, ReadOptions{fields}));
      },
      py::arg("path"), py::arg("fields") = "",
      "Reads a scan (.bin .pcd .ply .npy points) as an N x C float32 array: x y z intensity, then ring and time\n"
      "when the file has them. `fields` is the layout of a raw .bin (xyzi, xyzir, ...; default by name).");
  m.def(
      "write_scan",
      [](const std::string& path, const FloatArray& points, const std::string& fields, bool ascii, bool compress) {
        WriteOptions w;
        w.binary = !ascii, w.compress = compress, w.bin_fields = fields;
        write_scan(path, array_to_cloud(points), w);
      },
      py::arg("path"), py::arg("points"), py::arg("fields") = "", py::arg("ascii") = false, py::arg("compress") = false,
      "Writes N x 3..6 points (x y z [intensity] [ring] [time]) by extension: .bin .pcd .ply .npy.\n"
      "ascii: text PCD/PLY; compress: PCD binary_compressed (PCL's LZF).");
}

// Points <-> range images, and rings.
void bind_geometry(py::module_& m) {
  m.def(
      "project",
      [](const FloatArray& points, const std::string& profile, int rows, int cols) {
        const PointCloud c = array_to_cloud(points);
        const SensorProfile p = resolve_profile(profile, rows, cols);
        RangeImage im;
        {
          py::gil_scoped_release free;
          im = project(c, p);
        }
        return image_to_array(im);
      },
      py::arg("points"), py::arg("profile") = "kitti", py::arg("rows") = 0, py::arg("cols") = 0,
      "Points -> H x W x 2 range image (metres, intensity) of a sensor profile (kitti, durlar, carla, vlp16, ...,\n"
      "a profile .json or an Ouster metadata .json); rows/cols 0 = the profile's.");
  m.def(
      "unproject",
      [](const FloatArray& image, const std::string& profile) {
        const RangeImage im = array_to_image(image);
        return cloud_to_array(unproject(im, resolve_profile(profile, im.rows, im.cols)));
      },
      py::arg("image"), py::arg("profile") = "kitti",
      "H x W[ x 2] range image (metres) -> one point per pixel (zeros at the origin), N x 4.");
  m.def(
      "rings_from_order",
      [](const FloatArray& points) {
        const RingOrder o = rings_from_order(array_to_cloud(points));
        py::array_t<int32_t> ring(py::ssize_t(o.ring.size()));
        std::copy(o.ring.begin(), o.ring.end(), ring.mutable_data());
        return py::make_tuple(ring, o.rings, o.ring_major);
      },
      py::arg("points"),
      "Rings of a scan stored ring by ring (KITTI .bin): (ring per point, ring count, whether the order looked\n"
      "ring by ring). A new ring starts where the azimuth jumps back across the seam.");
}

// A capture's complete frames, one at a time as the file is read.
struct PyCaptureFrame {
  uint64_t frame_id = 0, timestamp_ns = 0;
  py::array_t<float> points;
  py::object image;  // H x W x 2, or None (Velodyne or Hesai with image=False)
};

class PyCapture {
 public:
  PyCapture(const std::string& path, const std::optional<std::string>& meta, const std::optional<std::string>& sensor,
            const std::optional<std::string>& calibration, const std::string& echo, int cols, bool image, int port) {
    CaptureOptions o;
    o.ouster_metadata = meta.value_or("");
    o.sensor = sensor.value_or("");
    o.sensor_calibration = calibration.value_or("");
    o.echo = echo_from_name(echo, "echo");
    o.image_cols = cols, o.image = image, o.udp_port = port;
    reader_ = std::make_unique<CaptureReader>(path, o);
  }

  PyCaptureFrame next() {
    std::optional<CaptureFrame> frame;
    {
      py::gil_scoped_release free;
      std::lock_guard<std::mutex> one_reader(mu_);  // threads may share the iterator
      if (std::optional<PendingCaptureFrame> f = reader_->next()) frame = f->make();
    }
    if (!frame) throw py::stop_iteration();
    PyCaptureFrame out;
    out.frame_id = frame->frame_id, out.timestamp_ns = frame->timestamp_ns;
    out.points = cloud_to_array(frame->cloud);
    out.image = frame->image.size() == 0 ? py::none() : py::object(image_to_array(frame->image));
    return out;
  }

  py::dict stats() {
    CaptureStats s;
    {
      py::gil_scoped_release free;
      std::lock_guard<std::mutex> one_reader(mu_);
      s = reader_->stats();
    }
    py::dict d;
    d["frames_complete"] = s.frames_complete, d["frames_incomplete"] = s.frames_incomplete;
    d["packets_used"] = s.packets_used, d["packets_skipped"] = s.packets_skipped;
    d["packets_other_port"] = s.packets_other_port;
    return d;
  }

 private:
  std::unique_ptr<CaptureReader> reader_;
  std::mutex mu_;
};

void bind_capture(py::module_& m) {
  py::class_<PyCaptureFrame>(m, "CaptureFrame", "One complete frame (revolution) of a capture.")
      .def_readonly("frame_id", &PyCaptureFrame::frame_id, "Ouster: the sensor's frame id; Velodyne, Hesai: the revolution")
      .def_readonly("timestamp_ns", &PyCaptureFrame::timestamp_ns, "Ouster: sensor time; Velodyne, Hesai: capture time")
      .def_readonly("points", &PyCaptureFrame::points, "N x 6 float32: x y z intensity ring time (returns only)")
      .def_readonly("image", &PyCaptureFrame::image, "H x W x 2 range image (metres, intensity), row 0 the top beam");
  py::class_<PyCapture>(m, "Capture",
                        "A .pcap / .pcapng capture's complete frames, read as they are iterated.\n\n"
                        "  for frame in tulip.Capture('drive.pcap', sensor='vlp16'):   # or meta='meta.json' (Ouster)\n"
                        "      dense = up.upsample(frame.points)\n\n"
                        "meta: an Ouster sensor's metadata JSON; sensor: a Velodyne or Hesai model (vlp16, vlp32c,\n"
                        "hdl32, hdl64, pandar64); calibration: a Velodyne per-laser table or a Hesai angle-correction\n"
                        "CSV; echo: 'strongest' or 'last' (dual-return captures); cols: Velodyne / Hesai range-image\n"
                        "width (0: the default); image: False for clouds only (Velodyne, Hesai); port: the lidar UDP\n"
                        "port (0: the metadata's, or 2368). Damaged files raise\n"
                        "DataError after the frames before the damage.")
      .def(py::init<const std::string&, const std::optional<std::string>&, const std::optional<std::string>&,
                    const std::optional<std::string>&, const std::string&, int, bool, int>(),
           py::arg("path"), py::arg("meta") = py::none(), py::arg("sensor") = py::none(),
           py::arg("calibration") = py::none(), py::arg("echo") = "strongest", py::arg("cols") = 0,
           py::arg("image") = true, py::arg("port") = 0)
      .def("__iter__", [](PyCapture& c) -> PyCapture& { return c; }, py::return_value_policy::reference_internal)
      .def("__next__", &PyCapture::next)
      .def_property_readonly("stats", &PyCapture::stats, "Frames and packets so far (complete once iterated).");
}

// Metrics and the shipped models.
void bind_evaluation(py::module_& m) {
  m.def("metrics", &metrics, py::arg("gt"), py::arg("pred"), py::arg("profile") = "kitti",
        py::arg("protocol") = "official", py::arg("factor") = 4, py::arg("mc") = 0,
        "The paper's metrics of a prediction against the truth, both full-resolution range images in metres\n"
        "(H x W or H x W x 2): {'all': {...}, 'bins': [...]} with the keys of `tulip metrics --json`.\n"
        "protocol: official (the paper's) or valid; factor: rows 0, f, 2f, ... were the input; mc: the MC\n"
        "dropout passes the prediction came from (0: one plain forward).");
  m.def("shipped_model", &find_shipped_model, py::arg("profile") = "kitti",
        "Path of the model shipped for a profile, or '' when none ships.");
}

void bind_upsampler(py::module_& m) {
  py::class_<PyUpsampler>(m, "Upsampler",
                          "Dense clouds out of sparse scans.\n\n"
                          "  up = tulip.Upsampler()                  # the shipped model for kitti\n"
                          "  dense = up.upsample(tulip.read_scan('000042.bin'))\n\n"
                          "checkpoint: a .pth of `tulip train` or the reference (None: the profile's shipped model);\n"
                          "mc: Monte-Carlo dropout passes (0 = one forward); threshold: the MC rule's lambda\n"
                          "(None: the profile's); device: cpu, cuda or cuda:N; precision: the network's GEMMs,\n"
                          "'fp32', 'bf16' (fp32 accumulation) or 'auto' (bf16 where the CPU has native bf16);\n"
                          "high: (rows, cols) of the output other than the model's (ILN answers any size).\n"
                          "Checkpoints of TULIP, LiDAR-SR and ILN (`tulip train --model`) all work.")
      .def(py::init<const std::optional<std::string>&, const std::string&, int, int, std::optional<float>, uint64_t,
                    const std::string&, const std::string&, const std::optional<std::pair<int, int>>&>(),
           py::arg("checkpoint") = py::none(), py::arg("profile") = "kitti", py::arg("mc") = 0, py::arg("mc_batch") = 8,
           py::arg("threshold") = py::none(), py::arg("seed") = 0, py::arg("device") = "cpu",
           py::arg("precision") = "auto", py::arg("high") = py::none())
      .def("upsample", &PyUpsampler::upsample, py::arg("input"), py::arg("return_image") = false,
           py::arg("return_sigma") = false,
           "input: a scan (N x 3..6 points) or a range image in metres (low-res H x W[ x 2], or full-res, whose rows\n"
           "0, f, 2f, ... are used). Returns the dense cloud (N x 4); with return_image / return_sigma also the\n"
           "predicted H x W x 2 range image and the MC sigma map (H x W, metres). Releases the GIL while it runs;\n"
           "Ctrl-C (KeyboardInterrupt) stops it between two network calls.")
      .def_property_readonly("checkpoint", &PyUpsampler::checkpoint, "The checkpoint in use.")
      .def_property_readonly("model", &PyUpsampler::model, "The model's kind: 'tulip', 'lidarsr' or 'iln'.")
      .def_property_readonly("input_shape", &PyUpsampler::input_shape, "The network's input rows, cols.")
      .def_property_readonly("output_shape", &PyUpsampler::output_shape, "The network's output rows, cols.");
}

}  // namespace

PYBIND11_MODULE(tulip, m) {
  m.doc() = "tulip: LiDAR scan upsampling with TULIP (CVPR 2024). NumPy arrays in and out; "
            "clouds are N x C float32 (x y z intensity [ring] [time]), range images H x W x 2 (metres, intensity).";
  py::register_exception<DataError>(m, "DataError", PyExc_ValueError);
  py::register_exception<UsageError>(m, "UsageError", PyExc_ValueError);
  bind_files(m);
  bind_geometry(m);
  bind_capture(m);
  bind_evaluation(m);
  bind_upsampler(m);
}
