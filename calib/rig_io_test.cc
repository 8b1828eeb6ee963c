#include "calib/rig_io.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "calib/synthetic_rig.h"

namespace conetrack::calib {
namespace {

namespace fs = std::filesystem;

std::string TempDir() {
  const fs::path p = fs::temp_directory_path() / ("conetrack_rig_io_test_" + std::to_string(::getpid()));
  fs::create_directories(p);
  return p.string();
}

void WriteFile(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
}

Rig TestRig() {
  const std::array<double, 8> dist{-0.21, 0.034, 0.0011, -0.0007, 0.012, 0, 0, 0};
  Rig rig = MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, dist);
  // Make cameras differ a little so that a camera mix-up is caught.
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    Intrinsics in = rig.cameras[i].intrinsics();
    in.fx += 1.25 * i;
    in.fy += 1.5 * i;
    in.cx += 0.3 * i;
    in.skew = 0.01 * i;
    rig.cameras[i] = Camera(rig.cameras[i].name(), 800, 600, in, rig.cameras[i].cam_from_world());
  }
  rig.calibration_date = "2026-12-13T04:00:00Z";
  rig.board = "checkerboard:8x6:115";
  rig.rms_px = 0.1234;
  return rig;
}

void ExpectSameRig(const Rig& a, const Rig& b, double tol) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (size_t i = 0; i < a.cameras.size(); ++i) {
    const Camera& ca = a.cameras[i];
    const Camera& cb = b.cameras[i];
    EXPECT_EQ(ca.name(), cb.name());
    EXPECT_EQ(ca.width(), cb.width());
    EXPECT_EQ(ca.height(), cb.height());
    EXPECT_NEAR(ca.intrinsics().fx, cb.intrinsics().fx, tol);
    EXPECT_NEAR(ca.intrinsics().fy, cb.intrinsics().fy, tol);
    EXPECT_NEAR(ca.intrinsics().cx, cb.intrinsics().cx, tol);
    EXPECT_NEAR(ca.intrinsics().cy, cb.intrinsics().cy, tol);
    EXPECT_NEAR(ca.intrinsics().skew, cb.intrinsics().skew, tol);
    for (int k = 0; k < 8; ++k) EXPECT_NEAR(ca.intrinsics().distortion[k], cb.intrinsics().distortion[k], tol) << k;
    EXPECT_LT((ca.cam_from_world().linear() - cb.cam_from_world().linear()).cwiseAbs().maxCoeff(), tol);
    EXPECT_LT((ca.cam_from_world().translation() - cb.cam_from_world().translation()).cwiseAbs().maxCoeff(), tol);
  }
}

TEST(RigIo, RoundTripsAgree) {
  const std::string dir = TempDir();
  const Rig rig = TestRig();
  for (const char* name : {"rig.json", "rig.xml", "rig.yml", "Calib.toml"}) {
    const std::string path = dir + "/" + name;
    SaveRig(rig, path);
    const Rig back = LoadRig(path);
    SCOPED_TRACE(name);
    ExpectSameRig(rig, back, 1e-9);
    EXPECT_NEAR(back.rms_px, rig.rms_px, 1e-12);
    EXPECT_EQ(back.world_frame, rig.world_frame);
  }
  // Chain: json -> toml -> xml -> json.
  SaveRig(LoadRig(dir + "/rig.json"), dir + "/chain.toml");
  SaveRig(LoadRig(dir + "/chain.toml"), dir + "/chain.xml");
  SaveRig(LoadRig(dir + "/chain.xml"), dir + "/chain.json");
  ExpectSameRig(rig, LoadRig(dir + "/chain.json"), 1e-9);
  // JSON keeps the provenance.
  const Rig j = LoadRig(dir + "/rig.json");
  EXPECT_EQ(j.board, "checkerboard:8x6:115");
  EXPECT_EQ(j.calibration_date, "2026-12-13T04:00:00Z");
  // Per-camera folders (the utrecht layout), loaded back as a list.
  const auto files = SaveRigAsOpenCvFolders(rig, dir + "/folders");
  ASSERT_EQ(files.size(), 6u);
  ExpectSameRig(rig, LoadRig(files), 1e-9);
  fs::remove_all(dir);
}

TEST(RigIo, DetectsFormatFromContent) {
  const std::string dir = TempDir();
  const Rig rig = TestRig();
  SaveRig(rig, dir + "/a.json");
  SaveRig(rig, dir + "/a.toml");
  SaveRig(rig, dir + "/a.xml");
  fs::copy_file(dir + "/a.json", dir + "/a_json.rig");
  fs::copy_file(dir + "/a.toml", dir + "/a_toml.rig");
  fs::copy_file(dir + "/a.xml", dir + "/a_xml.rig");
  EXPECT_EQ(DetectRigFormat(dir + "/a_json.rig"), RigFormat::kJson);
  EXPECT_EQ(DetectRigFormat(dir + "/a_toml.rig"), RigFormat::kToml);
  EXPECT_EQ(DetectRigFormat(dir + "/a_xml.rig"), RigFormat::kOpenCv);
  ExpectSameRig(rig, LoadRig(dir + "/a_toml.rig"), 1e-9);
  fs::remove_all(dir);
}

// Loads `text` written to `name`, expects failure with a message containing
// the file name and every fragment.
void ExpectLoadError(const std::string& name, const std::string& text, std::vector<std::string> fragments) {
  const std::string dir = TempDir();
  const std::string path = dir + "/" + name;
  WriteFile(path, text);
  try {
    LoadRig(path);
    ADD_FAILURE() << "loading " << name << " should fail";
  } catch (const RigFileError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    for (const auto& f : fragments) EXPECT_NE(msg.find(f), std::string::npos) << "'" << f << "' not in: " << msg;
  }
  fs::remove_all(dir);
}

std::string GoodJsonCamera(const std::string& fx, const std::string& rot_row0 = "[1,0,0]",
                           const std::string& name = "cam0") {
  return R"({"name":")" + name + R"(","width":800,"height":600,
   "intrinsics":{"fx":)" + fx + R"(,"fy":500,"cx":399.5,"cy":299.5,"distortion":[0,0,0,0,0]},
   "cam_from_world":{"rotation":[)" + rot_row0 + R"(,[0,1,0],[0,0,1]],"translation_m":[0,0,3]}})";
}

TEST(RigIo, MalformedJson) {
  ExpectLoadError("neg.json", R"({"cameras":[)" + GoodJsonCamera("-500") + "]}",
                  {"cameras[0] (cam0)", "intrinsics.fx", "positive", "-500"});
  ExpectLoadError("rot.json", R"({"cameras":[)" + GoodJsonCamera("500", "[1,0.1,0]") + "]}",
                  {"cameras[0] (cam0)", "cam_from_world.rotation", "orthonormal"});
  ExpectLoadError("refl.json", R"({"cameras":[)" + GoodJsonCamera("500", "[-1,0,0]") + "]}",
                  {"cam_from_world.rotation", "reflection"});
  ExpectLoadError("nocams.json", R"({"units":"metres"})", {"cameras", "missing"});
  ExpectLoadError("empty.json", R"({"cameras":[]})", {"cameras", "empty"});
  ExpectLoadError("syntax.json", "{\n\"cameras\": [\n  {,]}", {"line 3", "JSON syntax error"});
  ExpectLoadError("dup.json", R"({"cameras":[)" + GoodJsonCamera("500") + "," + GoodJsonCamera("500") + "]}",
                  {"cameras[1] (cam0)", "used twice"});
  ExpectLoadError("units.json", R"({"units":"feet","cameras":[)" + GoodJsonCamera("500") + "]}", {"units"});
  ExpectLoadError("rowsize.json",
                  R"({"cameras":[{"name":"c","width":8,"height":6,"intrinsics":{"fx":5,"fy":5,"cx":4,"cy":3},
                     "cam_from_world":{"rotation":[[1,0],[0,1,0],[0,0,1]],"translation_m":[0,0,0]}}]})",
                  {"cameras[0] (c)", "rotation[0]", "expected 3 numbers"});
  ExpectLoadError("nofy.json",
                  R"({"cameras":[{"name":"c","width":8,"height":6,"intrinsics":{"fx":5,"cx":4,"cy":3},
                     "cam_from_world":{"rotation":[[1,0,0],[0,1,0],[0,0,1]],"translation_m":[0,0,0]}}]})",
                  {"cameras[0] (c)", "intrinsics.fy", "missing"});
  ExpectLoadError("dist.json",
                  R"({"cameras":[{"name":"c","width":8,"height":6,"intrinsics":{"fx":5,"fy":5,"cx":4,"cy":3,
                     "distortion":[1,2,3]},
                     "cam_from_world":{"rotation":[[1,0,0],[0,1,0],[0,0,1]],"translation_m":[0,0,0]}}]})",
                  {"intrinsics.distortion", "got 3"});
  ExpectLoadError("center.json",
                  R"({"cameras":[{"name":"c","width":8,"height":6,"intrinsics":{"fx":5,"fy":5,"cx":4,"cy":3},
                     "cam_from_world":{"rotation":[[1,0,0],[0,1,0],[0,0,1]],"translation_m":[0,0,1]},
                     "center_in_world_m":[0,0,1]}]})",
                  {"center_in_world_m", "inconsistent"});
}

const char* kUtrechtLike = R"(<?xml version="1.0"?>
<opencv_storage>
<ImageWidth>644</ImageWidth><ImageHeight>486</ImageHeight>
<CameraMatrix type_id="opencv-matrix"><rows>3</rows><cols>3</cols><dt>f</dt>
  <data>%FX% 0. 3.3e+02 0. 4.9e+02 2.2e+02 0. 0. 1.</data></CameraMatrix>
<DistortionCoeffs type_id="opencv-matrix"><rows>1</rows><cols>5</cols><dt>f</dt>
  <data>-3.6e-01 2.0e-01 3.2e-04 1.7e-05 -7.1e-02</data></DistortionCoeffs>
<Rotation type_id="opencv-matrix"><rows>%RROWS%</rows><cols>1</cols><dt>d</dt>
  <data>%ROT%</data></Rotation>
<Translation type_id="opencv-matrix"><rows>3</rows><cols>1</cols><dt>d</dt>
  <data>289.0 1008.0 5836.3</data></Translation>
</opencv_storage>
)";

std::string Utrecht(const std::string& fx, const std::string& rows, const std::string& rot) {
  std::string s = kUtrechtLike;
  s.replace(s.find("%FX%"), 4, fx);
  s.replace(s.find("%RROWS%"), 7, rows);
  s.replace(s.find("%ROT%"), 5, rot);
  return s;
}

TEST(RigIo, OpenCvSingleCamera) {
  const std::string dir = TempDir();
  WriteFile(dir + "/config.xml", Utrecht("4.9e+02", "3", "-1.37 0.49 0.61"));
  const Rig rig = LoadRig(dir + "/config.xml");
  ASSERT_EQ(rig.cameras.size(), 1u);
  const Camera& c = rig.cameras[0];
  EXPECT_EQ(c.width(), 644);
  EXPECT_NEAR(c.intrinsics().fx, 490, 1e-3);
  EXPECT_NEAR(c.intrinsics().distortion[0], -0.36, 1e-6);
  EXPECT_NEAR(c.cam_from_world().translation().z(), 5.8363, 1e-9);  // mm -> m
  // Named after the folder when the file is called config.xml.
  EXPECT_EQ(c.name(), fs::path(dir).filename().string());
  fs::remove_all(dir);
}

TEST(RigIo, MalformedOpenCv) {
  ExpectLoadError("negf.xml", Utrecht("-4.9e+02", "3", "-1.37 0.49 0.61"), {"CameraMatrix(0,0)", "positive"});
  ExpectLoadError("rsize.xml", Utrecht("4.9e+02", "2", "-1.37 0.49"), {"Rotation", "wrong size"});
  std::string s = Utrecht("4.9e+02", "3", "1 0 0 0 1 0 0 0 1.5");
  s.replace(s.find("<rows>3</rows><cols>1</cols><dt>d</dt>\n  <data>1 0 0"), 28, "<rows>3</rows><cols>3</cols>");
  ExpectLoadError("nonortho2.xml", s, {"Rotation", "orthonormal"});
  ExpectLoadError("garbage.xml", "<?xml version=\"1.0\"?>\n<opencv_storage>\n<CameraMatrix>", {});
  std::string nok = kUtrechtLike;
  nok.replace(nok.find("<CameraMatrix"), nok.find("</CameraMatrix>") + 15 - nok.find("<CameraMatrix"), "");
  ExpectLoadError("nok.xml", nok, {"CameraMatrix", "missing"});
  std::string nosize = Utrecht("4.9e+02", "3", "-1.37 0.49 0.61");
  nosize.replace(nosize.find("<ImageWidth>"), std::string("<ImageWidth>644</ImageWidth><ImageHeight>486</ImageHeight>").size(), "");
  ExpectLoadError("nosize.xml", nosize, {"ImageWidth/ImageHeight", "missing"});
}

TEST(RigIo, MalformedToml) {
  const std::string good_head = "[cam_1]\nname = \"a\"\nsize = [ 800.0, 600.0,]\n";
  const std::string good_matrix = "matrix = [ [ 500.0, 0.0, 400.0,], [ 0.0, 500.0, 300.0,], [ 0.0, 0.0, 1.0,],]\n";
  const std::string good_tail = "distortions = [ 0.0, 0.0, 0.0, 0.0,]\nrotation = [ 0.1, 0.2, 0.3,]\ntranslation = [ 0.1, 0.2, 3.0,]\n";
  // Sanity: the good one loads.
  {
    const std::string dir = TempDir();
    WriteFile(dir + "/ok.toml", "# comment\n" + good_head + good_matrix + good_tail + "\n[metadata]\nerror = 0.5\n");
    const Rig rig = LoadRig(dir + "/ok.toml");
    ASSERT_EQ(rig.cameras.size(), 1u);
    EXPECT_EQ(rig.cameras[0].name(), "a");
    EXPECT_DOUBLE_EQ(rig.rms_px, 0.5);
    EXPECT_DOUBLE_EQ(rig.cameras[0].cam_from_world().translation().z(), 3.0);
    fs::remove_all(dir);
  }
  ExpectLoadError("neg.toml",
                  good_head + "matrix = [ [ -500.0, 0.0, 400.0,], [ 0.0, 500.0, 300.0,], [ 0.0, 0.0, 1.0,],]\n" + good_tail,
                  {"[cam_1] (a)", "matrix[0][0]", "positive"});
  ExpectLoadError("msize.toml", good_head + "matrix = [ [ 500.0, 0.0,], [ 0.0, 500.0, 300.0,], [ 0.0, 0.0, 1.0,],]\n" + good_tail,
                  {"line 4", "[cam_1]", "matrix", "wrong size"});
  ExpectLoadError("notrans.toml", good_head + good_matrix + "rotation = [ 0.1, 0.2, 0.3,]\n",
                  {"[cam_1]", "translation", "missing"});
  ExpectLoadError("syntax.toml", good_head + good_matrix + "rotation = [ 0.1, 0.2 0.3,]\n",
                  {"line 5", "expected ',' or ']'"});
  ExpectLoadError("nocam.toml", "[metadata]\nerror = 0.1\n", {"no camera"});
  ExpectLoadError("rot3.toml",
                  good_head + good_matrix + "rotation = [ [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0] ]\ntranslation = [0.0, 0.0, 1.0]\n",
                  {"[cam_1] (a)", "rotation", "orthonormal"});
  ExpectLoadError("fish.toml", good_head + good_matrix + good_tail + "fisheye = true\n", {"fisheye", "not supported"});
}

TEST(RigIo, MissingCameraInListAndFile) {
  ExpectLoadError("none.json", R"({"cameras": [)" + GoodJsonCamera("500") + "]", {"JSON syntax error"});
  try {
    LoadRig("/nonexistent/dir/rig.json");
    ADD_FAILURE();
  } catch (const RigFileError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/dir/rig.json"), std::string::npos);
  }
}

TEST(RigIo, ValidateRigNamesCameraAndField) {
  Rig rig = TestRig();
  std::string error;
  EXPECT_TRUE(ValidateRig(rig, &error)) << error;
  Eigen::Isometry3d bad = rig.cameras[2].cam_from_world();
  bad.linear()(0, 0) *= 1.01;
  rig.cameras[2].set_cam_from_world(bad);
  EXPECT_FALSE(ValidateRig(rig, &error));
  EXPECT_NE(error.find("cameras[2] (cam2)"), std::string::npos) << error;
  EXPECT_NE(error.find("rotation"), std::string::npos) << error;
  EXPECT_FALSE(ValidateRig(Rig{}, &error));
  // Saving an invalid rig is refused.
  EXPECT_THROW(SaveRig(rig, TempDir() + "/bad.json"), RigFileError);
}

TEST(RigIo, WarningsOnImplausibleRig) {
  Rig rig = TestRig();
  EXPECT_TRUE(RigWarnings(rig).empty());
  // Translations in millimetres read as metres: centres at kilometres.
  Rig mm = rig;
  for (Camera& c : mm.cameras) {
    Eigen::Isometry3d T = c.cam_from_world();
    T.translation() *= 1000;
    c.set_cam_from_world(T);
  }
  bool found = false;
  for (const auto& w : RigWarnings(mm)) found |= w.find("millimetres") != std::string::npos;
  EXPECT_TRUE(found);
  // A camera turned round (180 degrees about its y axis, same centre) looks away from the rig.
  Rig inv = rig;
  {
    Camera& c = inv.cameras[3];
    const Eigen::Vector3d center = c.center_in_world();
    Eigen::Isometry3d T = c.cam_from_world();
    T.linear() = Eigen::Vector3d(-1, 1, -1).asDiagonal() * T.linear();
    T.translation() = -T.linear() * center;
    c.set_cam_from_world(T);
  }
  found = false;
  for (const auto& w : RigWarnings(inv)) found |= w.find("looks away") != std::string::npos;
  EXPECT_TRUE(found);
}

TEST(RigIo, UtrechtConfigFiles) {
  const char* data = std::getenv("CONETRACK_DATA");
  const std::string root = data ? std::string(data) + "/utrecht" : "";
  if (root.empty() || !fs::exists(root + "/cam1/config.xml"))
    GTEST_SKIP() << "utrecht data absent (set CONETRACK_DATA to the shared data folder)";
  std::vector<std::string> files;
  for (int i = 1; i <= 4; ++i) files.push_back(root + "/cam" + std::to_string(i) + "/config.xml");
  const Rig rig = LoadRig(files);
  ASSERT_EQ(rig.cameras.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    const Camera& c = rig.cameras[i];
    EXPECT_EQ(c.name(), "cam" + std::to_string(i + 1));
    EXPECT_EQ(c.width(), 644);  // from the video beside config.xml
    EXPECT_EQ(c.height(), 486);
    EXPECT_GT(c.intrinsics().fx, 400);
    EXPECT_LT(c.intrinsics().fx, 600);
    EXPECT_LT(c.intrinsics().distortion[0], -0.2);
    // Cameras stand a few metres from the board, above the floor (world up is -Z).
    EXPECT_GT(c.center_in_world().norm(), 2.0);
    EXPECT_LT(c.center_in_world().norm(), 10.0);
    EXPECT_LT(c.center_in_world().z(), 0.0);
  }
  // cam1 from its file: Translation in mm -> metres.
  EXPECT_NEAR(rig.cameras[0].cam_from_world().translation().z(), 5.8363675632258164, 1e-9);
  // Round trip through every format keeps the values.
  const std::string dir = TempDir();
  for (const char* name : {"u.json", "u.toml", "u.xml"}) {
    SaveRig(rig, dir + "/" + name);
    ExpectSameRig(rig, LoadRig(dir + "/" + name), 1e-9);
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace conetrack::calib
