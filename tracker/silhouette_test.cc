// Tests of the silhouette stage: synthetic scenes with texture, a shape, a
// soft cast shadow and a global illumination change (grey and colour), and
// the real Utrecht sequence when CONETRACK_DATA is available.
#include "tracker/silhouette.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <random>

#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

namespace conetrack::tracker {
namespace {

// A deterministic textured background (BGR, 8-bit): smooth gradients plus
// blotches, a little like a studio wall and floor.
cv::Mat TexturedBackground(cv::Size size, uint32_t seed) {
  cv::Mat noise(size / 8, CV_32FC3);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, cv::Scalar::all(-60), cv::Scalar::all(60));
  cv::Mat up;
  cv::resize(noise, up, size, 0, 0, cv::INTER_CUBIC);
  cv::Mat bg(size, CV_32FC3);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) {
      const float base = 90.f + 60.f * y / size.height;
      bg.at<cv::Vec3f>(y, x) = cv::Vec3f(base * 0.7f, base * 1.1f, base * 0.9f) + up.at<cv::Vec3f>(y, x);
    }
  cv::Mat fine(size, CV_32FC3);
  rng.fill(fine, cv::RNG::NORMAL, cv::Scalar::all(0), cv::Scalar::all(8));
  cv::GaussianBlur(fine, fine, cv::Size(3, 3), 0.8);
  bg += fine;
  cv::Mat out;
  bg.convertTo(out, CV_8UC3);
  return out;
}

cv::Mat AddNoise(const cv::Mat& img, double sigma, cv::RNG* rng) {
  cv::Mat f, n(img.size(), CV_32FC(img.channels()));
  img.convertTo(f, CV_32F);
  rng->fill(n, cv::RNG::NORMAL, cv::Scalar::all(0), cv::Scalar::all(sigma));
  f += n;
  cv::Mat out;
  f.convertTo(out, img.type());
  return out;
}

// The scene: a "person" (head, torso, arm), a soft shadow on the floor beside
// it (brightness x 0.55, blurred edge), and a global gain.
struct Scene {
  cv::Mat image;       // what the camera sees
  cv::Mat truth;       // the person's mask (0/255)
  cv::Mat shadow;      // the shadow's core (0/255), outside the person
};

Scene MakeScene(const cv::Mat& background, double gain, cv::RNG* rng) {
  const cv::Size size = background.size();
  Scene s;
  s.truth = cv::Mat::zeros(size, CV_8UC1);
  cv::ellipse(s.truth, cv::Point(300, 150), cv::Size(30, 38), 0, 0, 360, cv::Scalar(255), cv::FILLED);
  cv::ellipse(s.truth, cv::Point(300, 290), cv::Size(55, 110), 0, 0, 360, cv::Scalar(255), cv::FILLED);
  cv::line(s.truth, cv::Point(340, 230), cv::Point(430, 330), cv::Scalar(255), 24);
  cv::Mat shadow_soft = cv::Mat::zeros(size, CV_32FC1);
  cv::ellipse(shadow_soft, cv::Point(470, 430), cv::Size(140, 40), -10, 0, 360, cv::Scalar(1.0), cv::FILLED);
  cv::GaussianBlur(shadow_soft, shadow_soft, cv::Size(0, 0), 8);
  cv::Mat f;
  background.convertTo(f, CV_32F);
  std::vector<cv::Mat> ch;
  cv::split(f, ch);
  for (cv::Mat& c : ch) c = c.mul(1.0 - 0.45 * shadow_soft) * gain;
  cv::merge(ch, f);
  // The person: a clothing texture of its own, darker and bluish.
  cv::Mat person(size, CV_32FC3);
  rng->fill(person, cv::RNG::NORMAL, cv::Scalar(120, 60, 50), cv::Scalar::all(15));
  cv::GaussianBlur(person, person, cv::Size(5, 5), 1.5);
  person.copyTo(f, s.truth);
  cv::Mat img;
  f.convertTo(img, CV_8UC3);
  s.image = AddNoise(img, 2.0, rng);
  s.shadow = (shadow_soft > 0.6) & (s.truth == 0);
  return s;
}

cv::Mat Grey(const cv::Mat& bgr) {
  cv::Mat g;
  cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
  return g;
}

struct Result {
  double iou;
  double shadow_fg_fraction;
};

Result RunScene(bool colour, double gain) {
  const cv::Mat bg = TexturedBackground(cv::Size(640, 480), 7);
  cv::RNG rng(42);
  std::vector<cv::Mat> learn;
  for (int i = 0; i < 20; ++i) {
    const cv::Mat f = AddNoise(bg, 2.0, &rng);
    learn.push_back(colour ? f : Grey(f));
  }
  BackgroundModel model;
  model.Learn(learn);
  const Scene scene = MakeScene(bg, gain, &rng);
  cv::Mat mask, classes;
  model.Segment(colour ? scene.image : Grey(scene.image), &mask, &classes);
  EXPECT_EQ(mask.type(), CV_8UC1);
  EXPECT_EQ(mask.size(), bg.size());
  Result r;
  r.iou = MaskIoU(mask, scene.truth);
  r.shadow_fg_fraction =
      static_cast<double>(cv::countNonZero(mask & scene.shadow)) / std::max(1, cv::countNonZero(scene.shadow));
  return r;
}

TEST(Silhouette, ColourSceneWithShadow) {
  const Result r = RunScene(/*colour=*/true, 1.0);
  EXPECT_GT(r.iou, 0.95);
  EXPECT_LT(r.shadow_fg_fraction, 0.02);
}

TEST(Silhouette, GreySceneWithShadow) {
  const Result r = RunScene(/*colour=*/false, 1.0);
  EXPECT_GT(r.iou, 0.93);
  EXPECT_LT(r.shadow_fg_fraction, 0.05);
}

TEST(Silhouette, IlluminationChange) {
  for (bool colour : {true, false}) {
    for (double gain : {0.75, 1.2}) {
      const Result r = RunScene(colour, gain);
      EXPECT_GT(r.iou, 0.92) << "colour " << colour << " gain " << gain;
      EXPECT_LT(r.shadow_fg_fraction, 0.05) << "colour " << colour << " gain " << gain;
    }
  }
}

TEST(Silhouette, GainIsEstimated) {
  const cv::Mat bg = TexturedBackground(cv::Size(320, 240), 3);
  BackgroundModel model;
  model.Learn({bg});
  cv::Mat darker;
  bg.convertTo(darker, -1, 0.8);
  EXPECT_NEAR(model.EstimateGain(darker), 0.8, 0.02);
}

TEST(Silhouette, WithoutShadowToleranceTheShadowIsForeground) {
  // The same scene with the shadow tests disabled: the test above is meaningful.
  const cv::Mat bg = TexturedBackground(cv::Size(640, 480), 7);
  cv::RNG rng(42);
  SilhouetteOptions o;
  o.shadow_min_ratio = 0.95;
  BackgroundModel model(o);
  model.Learn({AddNoise(bg, 2.0, &rng), AddNoise(bg, 2.0, &rng)});
  const Scene scene = MakeScene(bg, 1.0, &rng);
  cv::Mat mask;
  model.Segment(scene.image, &mask);
  const double frac = static_cast<double>(cv::countNonZero(mask & scene.shadow)) / cv::countNonZero(scene.shadow);
  EXPECT_GT(frac, 0.5);
}

TEST(Silhouette, CleanUpKeepsLargestBlobAndFillsHoles) {
  cv::Mat raw = cv::Mat::zeros(200, 200, CV_8UC1);
  cv::rectangle(raw, cv::Rect(50, 50, 80, 100), cv::Scalar(255), cv::FILLED);
  cv::rectangle(raw, cv::Rect(80, 80, 10, 10), cv::Scalar(0), cv::FILLED);  // a hole
  cv::rectangle(raw, cv::Rect(160, 10, 8, 8), cv::Scalar(255), cv::FILLED);  // a speck
  raw.at<uint8_t>(5, 5) = 255;                                                // salt
  SilhouetteOptions o;
  o.max_blobs = 1;
  cv::Mat mask;
  CleanSilhouette(raw, o, &mask);
  cv::Mat expected = cv::Mat::zeros(200, 200, CV_8UC1);
  cv::rectangle(expected, cv::Rect(50, 50, 80, 100), cv::Scalar(255), cv::FILLED);
  EXPECT_GT(MaskIoU(mask, expected), 0.99);
  EXPECT_EQ(CountBlobs(mask, 1), 1);
  // ROI: nothing outside it.
  o.roi = cv::Rect(0, 0, 100, 200);
  CleanSilhouette(raw, o, &mask);
  EXPECT_EQ(cv::countNonZero(mask(cv::Rect(100, 0, 100, 200))), 0);
}

// The colour classes against the formulas of silhouette.h evaluated here from mean() and stddev() (Classify reads
// constants precomputed at Finish()): equal before and after set_options() changes min_sigma (Finish() again).
TEST(Silhouette, ColourClassesFollowTheHorprasertFormulas) {
  const cv::Size size(640, 480);  // MakeScene's person and shadow need it
  const cv::Mat bg = TexturedBackground(size, 11);
  cv::RNG rng(5);
  std::vector<cv::Mat> empty;
  for (int i = 0; i < 12; ++i) empty.push_back(AddNoise(bg, 3, &rng));
  BackgroundModel model;
  model.Learn(empty);
  const Scene scene = MakeScene(bg, 0.9, &rng);
  for (double min_sigma : {3.0, 7.0}) {
    SilhouetteOptions o = model.options();
    o.min_sigma = min_sigma;
    model.set_options(o);
    cv::Mat classes;
    model.Classify(scene.image, &classes);
    const float inv_gain = static_cast<float>(1.0 / model.EstimateGain(scene.image));
    int mismatches = 0, foreground = 0, shadow = 0;
    for (int y = 0; y < size.height; ++y)
      for (int x = 0; x < size.width; ++x) {
        const cv::Vec3b in = scene.image.at<cv::Vec3b>(y, x);
        const cv::Vec3f e = model.mean().at<cv::Vec3f>(y, x), sd = model.stddev().at<cv::Vec3f>(y, x);
        float d2 = 0, ie = 0, ee = 0, emax = 0, imax = 0, iv[3];
        for (int c = 0; c < 3; ++c) {
          const float ic = in[c] * inv_gain, w = 1.f / sd[c];
          iv[c] = ic;
          d2 += (ic - e[c]) * w * ((ic - e[c]) * w);
          ie += ic * e[c] * w * w;
          ee += e[c] * e[c] * w * w;
          emax = std::max(emax, e[c]);
          imax = std::max(imax, ic);
        }
        uint8_t expect = kSilhouetteBackground;
        if (!(d2 < 3.f * static_cast<float>(o.bg_sigmas * o.bg_sigmas) ||
              (emax < o.min_brightness && imax < o.min_brightness))) {
          const float alpha = ie / ee;
          float cd2 = 0, cda = 0, en = 0;
          for (int c = 0; c < 3; ++c) {
            const float r = iv[c] - alpha * e[c];
            cd2 += (r / sd[c]) * (r / sd[c]);
            cda += r * r;
            en += e[c] * e[c];
          }
          const bool chroma = cd2 > 3.f * static_cast<float>(o.chroma_sigmas * o.chroma_sigmas) &&
                              cda > static_cast<float>(o.chroma_abs * o.chroma_abs) * std::max(en, 1.f);
          expect = chroma || alpha < o.shadow_min_ratio || alpha > o.highlight_max_ratio ? kSilhouetteForeground
                                                                                          : kSilhouetteShadow;
        }
        mismatches += classes.at<uint8_t>(y, x) != expect;
        foreground += expect == kSilhouetteForeground;
        shadow += expect == kSilhouetteShadow;
      }
    // Float rounding may differ from the library's at a threshold: allow a handful of pixels, no more.
    EXPECT_LE(mismatches, 3) << "min_sigma " << min_sigma;
    EXPECT_GT(foreground, 200) << "min_sigma " << min_sigma;  // the person
    EXPECT_GT(shadow, 20) << "min_sigma " << min_sigma;       // the cast shadow
  }
}

TEST(Silhouette, IgnoreMaskAndBadInput) {
  const cv::Mat bg = Grey(TexturedBackground(cv::Size(320, 240), 5));
  BackgroundModel model;
  EXPECT_THROW(model.Finish(), std::logic_error);
  model.Learn({bg});
  cv::Mat img = bg.clone();
  cv::rectangle(img, cv::Rect(100, 50, 60, 120), cv::Scalar(10), cv::FILLED);
  cv::Mat mask;
  model.Segment(img, &mask);
  EXPECT_GT(cv::countNonZero(mask), 6000);
  cv::Mat ignore = cv::Mat::zeros(bg.size(), CV_8UC1);
  ignore(cv::Rect(90, 40, 80, 140)).setTo(255);
  model.SetIgnoreMask(ignore);
  model.Segment(img, &mask);
  EXPECT_EQ(cv::countNonZero(mask), 0);
  cv::Mat wrong(100, 100, CV_8UC1, cv::Scalar(0));
  EXPECT_THROW(model.Segment(wrong, &mask), std::invalid_argument);
  EXPECT_THROW(model.AddFrame(cv::Mat(240, 320, CV_8UC3)), std::invalid_argument);
  SilhouetteOptions bad;
  bad.max_blobs = 0;
  std::string error;
  EXPECT_FALSE(bad.IsValid(&error));
  EXPECT_NE(error.find("max_blobs"), std::string::npos);
}

// Real footage: four cameras, background learnt from background.avi, the
// person (and the chair) segmented in frames of video.avi.
TEST(Silhouette, UtrechtSaneMasks) {
  const char* data = std::getenv("CONETRACK_DATA");
  const std::filesystem::path dir = data ? std::filesystem::path(data) / "utrecht" : "";
  if (!data || !std::filesystem::exists(dir / "cam1" / "video.avi"))
    GTEST_SKIP() << "utrecht data not found (set CONETRACK_DATA to the folder holding utrecht/); skipping";
  for (int cam = 1; cam <= 4; ++cam) {
    const std::string cdir = (dir / ("cam" + std::to_string(cam))).string();
    cv::VideoCapture bgv(cdir + "/background.avi");
    ASSERT_TRUE(bgv.isOpened()) << cdir;
    BackgroundModel model;
    cv::Mat f;
    for (int i = 0; i < 40 && bgv.read(f); ++i) model.AddFrame(f);
    model.Finish();
    cv::VideoCapture v(cdir + "/video.avi");
    ASSERT_TRUE(v.isOpened()) << cdir;
    for (int i = 0; i < 60 && v.read(f); ++i) {
      if (i % 20 != 0) continue;
      cv::Mat mask;
      model.Segment(f, &mask);
      const double area = static_cast<double>(cv::countNonZero(mask)) / mask.total();
      EXPECT_GT(area, 0.01) << "cam" << cam << " frame " << i;
      EXPECT_LT(area, 0.30) << "cam" << cam << " frame " << i;
      // One main blob (person + chair): the largest holds at least 75% of the mask
      // (cam3 also sees the checkerboard stand, moved since background.avi).
      cv::Mat largest = mask.clone();
      KeepLargestBlobs(&largest, 1, 1.0, 0);
      EXPECT_GT(cv::countNonZero(largest), 0.75 * cv::countNonZero(mask)) << "cam" << cam << " frame " << i;
    }
  }
}

}  // namespace
}  // namespace conetrack::tracker
