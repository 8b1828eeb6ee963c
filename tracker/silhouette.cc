// Background subtraction and silhouette clean-up; see silhouette.h.
#include "tracker/silhouette.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

namespace conetrack::tracker {

bool SilhouetteOptions::IsValid(std::string* error) const {
  std::ostringstream e;
  if (!(min_sigma > 0)) e << "min_sigma must be > 0 (grey levels), got " << min_sigma;
  else if (!(bg_sigmas > 0)) e << "bg_sigmas must be > 0, got " << bg_sigmas;
  else if (!(chroma_sigmas > 0)) e << "chroma_sigmas must be > 0, got " << chroma_sigmas;
  else if (!(chroma_abs >= 0)) e << "chroma_abs must be >= 0, got " << chroma_abs;
  else if (!(shadow_min_ratio > 0 && shadow_min_ratio <= 1))
    e << "shadow_min_ratio must be in (0, 1], got " << shadow_min_ratio;
  else if (!(highlight_max_ratio >= 1)) e << "highlight_max_ratio must be >= 1, got " << highlight_max_ratio;
  else if (!(min_brightness >= 0)) e << "min_brightness must be >= 0, got " << min_brightness;
  else if (ncc_radius < 1 || ncc_radius > 10) e << "ncc_radius must be in [1, 10], got " << ncc_radius;
  else if (!(ncc_min >= -1 && ncc_min <= 1)) e << "ncc_min must be in [-1, 1], got " << ncc_min;
  else if (open_radius_px < 0 || close_radius_px < 0)
    e << "open_radius_px and close_radius_px must be >= 0";
  else if (max_blobs < 1) e << "max_blobs must be >= 1, got " << max_blobs;
  else if (!(min_blob_fraction >= 0 && min_blob_fraction <= 1))
    e << "min_blob_fraction must be in [0, 1], got " << min_blob_fraction;
  else if (min_blob_area_px < 0 || max_hole_area_px < 0) e << "areas must be >= 0";
  else if (roi.width < 0 || roi.height < 0) e << "roi must have a non-negative size";
  const std::string s = e.str();
  if (!s.empty() && error) *error = "SilhouetteOptions: " + s;
  return s.empty();
}

BackgroundModel::BackgroundModel(SilhouetteOptions options) { set_options(options); }

void BackgroundModel::set_options(const SilhouetteOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument(error);
  options_ = options;
  if (ready_) Finish();  // recompute derived statistics (min_sigma, NCC radius)
}

void BackgroundModel::Clear() {
  size_ = cv::Size();
  channels_ = 0;
  count_ = 0;
  ready_ = false;
  sum_.release();
  sum_sq_.release();
  mean_.release();
  std_.release();
  inv_std_.release();
  ee_.release();
}

void BackgroundModel::AddFrame(const cv::Mat& image) {
  if (image.empty()) throw std::invalid_argument("BackgroundModel::AddFrame: empty image");
  if (image.type() != CV_8UC1 && image.type() != CV_8UC3)
    throw std::invalid_argument("BackgroundModel::AddFrame: expected CV_8UC1 or CV_8UC3, got type " +
                                std::to_string(image.type()));
  if (count_ == 0) {
    size_ = image.size();
    channels_ = image.channels();
    sum_ = cv::Mat::zeros(size_, CV_64FC(channels_));
    sum_sq_ = cv::Mat::zeros(size_, CV_64FC(channels_));
  } else if (image.size() != size_ || image.channels() != channels_) {
    std::ostringstream e;
    e << "BackgroundModel::AddFrame: frame " << count_ << " is " << image.cols << "x" << image.rows << "x"
      << image.channels() << ", the first frame was " << size_.width << "x" << size_.height << "x" << channels_;
    throw std::invalid_argument(e.str());
  }
  cv::Mat f;
  image.convertTo(f, CV_64F);
  sum_ += f;
  sum_sq_ += f.mul(f);
  ++count_;
  ready_ = false;
}

void BackgroundModel::Finish() {
  if (count_ == 0) throw std::logic_error("BackgroundModel::Finish: no frame learnt");
  cv::Mat mean = sum_ / count_;
  cv::Mat var = sum_sq_ / count_ - mean.mul(mean);
  var = cv::max(var, 0.0);
  cv::Mat sd;
  cv::sqrt(var, sd);
  sd = cv::max(sd, options_.min_sigma);
  mean.convertTo(mean_, CV_32F);
  sd.convertTo(std_, CV_32F);
  if (channels_ == 3) {
    cv::transform(mean_, mean_grey_, cv::Matx13f(0.114f, 0.587f, 0.299f));
    // Classify()'s per-pixel constants: 1 / sigma_c and sum_c E_c^2 / sigma_c^2 (the same float operations, in
    // the same order, as computed per frame before: the classes are bit-identical).
    inv_std_.create(size_, CV_32FC3);
    ee_.create(size_, CV_32FC1);
    for (int y = 0; y < size_.height; ++y) {
      const float* e = mean_.ptr<float>(y);
      const float* sdv = std_.ptr<float>(y);
      float* iw = inv_std_.ptr<float>(y);
      float* ee = ee_.ptr<float>(y);
      for (int x = 0; x < size_.width; ++x) {
        float sum = 0;
        for (int c = 0; c < 3; ++c) {
          const float ec = e[3 * x + c], w = 1.f / sdv[3 * x + c];
          iw[3 * x + c] = w;
          sum += ec * ec * w * w;
        }
        ee[x] = sum;
      }
    }
  } else {
    mean_grey_ = mean_.clone();
  }
  const int k = 2 * options_.ncc_radius + 1;
  cv::boxFilter(mean_grey_, mean_local_mean_, CV_32F, cv::Size(k, k));
  cv::Mat sq;
  cv::boxFilter(mean_grey_.mul(mean_grey_), sq, CV_32F, cv::Size(k, k));
  cv::Mat lv = sq - mean_local_mean_.mul(mean_local_mean_);
  lv = cv::max(lv, 0.0);
  cv::sqrt(lv, mean_local_std_);
  ready_ = true;
}

void BackgroundModel::Learn(const std::vector<cv::Mat>& frames) {
  Clear();
  for (const cv::Mat& f : frames) AddFrame(f);
  Finish();
}

void BackgroundModel::SetIgnoreMask(const cv::Mat& ignore) {
  if (ignore.empty()) {
    ignore_.release();
    return;
  }
  if (ignore.type() != CV_8UC1 || (ready_ && ignore.size() != size_))
    throw std::invalid_argument("BackgroundModel::SetIgnoreMask: expected a CV_8UC1 mask of the model's size");
  ignore_ = ignore.clone();
}

static void CheckInput(const BackgroundModel& m, const cv::Mat& image, const char* what) {
  if (!m.ready()) throw std::logic_error(std::string(what) + ": the background has not been learnt (call Learn)");
  if (image.size() != m.size() || image.channels() != m.channels() || image.depth() != CV_8U) {
    std::ostringstream e;
    e << what << ": image is " << image.cols << "x" << image.rows << "x" << image.channels()
      << " (depth " << image.depth() << "), the background model is " << m.size().width << "x"
      << m.size().height << "x" << m.channels() << " 8-bit";
    throw std::invalid_argument(e.str());
  }
}

double BackgroundModel::EstimateGain(const cv::Mat& image) const {
  if (!options_.compensate_global_gain) return 1.0;
  CheckInput(*this, image, "BackgroundModel::EstimateGain");
  std::vector<float> ratios;
  ratios.reserve((size_.width / 4 + 1) * (size_.height / 4 + 1));
  for (int y = 2; y < size_.height; y += 4) {
    const uint8_t* row = image.ptr<uint8_t>(y);
    const float* e = mean_grey_.ptr<float>(y);
    for (int x = 2; x < size_.width; x += 4) {
      float ig;
      if (channels_ == 3) {
        const uint8_t* p = row + 3 * x;
        ig = 0.114f * p[0] + 0.587f * p[1] + 0.299f * p[2];
      } else {
        ig = row[x];
      }
      if (e[x] > 20.f && e[x] < 250.f && ig < 254.f) ratios.push_back(ig / e[x]);
    }
  }
  if (ratios.size() < 16) return 1.0;
  auto mid = ratios.begin() + ratios.size() / 2;
  std::nth_element(ratios.begin(), mid, ratios.end());
  const double gain = *mid;
  return std::clamp(gain, 0.25, 4.0);
}

void BackgroundModel::Classify(const cv::Mat& image, cv::Mat* classes) const {
  CheckInput(*this, image, "BackgroundModel::Classify");
  const SilhouetteOptions& o = options_;
  const float inv_gain = static_cast<float>(1.0 / EstimateGain(image));
  classes->create(size_, CV_8UC1);
  const float bg2 = static_cast<float>(o.bg_sigmas * o.bg_sigmas);
  const float lo = static_cast<float>(o.shadow_min_ratio), hi = static_cast<float>(o.highlight_max_ratio);
  const float dark = static_cast<float>(o.min_brightness);

  if (channels_ == 3) {
    const float cs2 = static_cast<float>(o.chroma_sigmas * o.chroma_sigmas);
    const float ca2 = static_cast<float>(o.chroma_abs * o.chroma_abs);
    for (int y = 0; y < size_.height; ++y) {
      const uint8_t* in = image.ptr<uint8_t>(y);
      const float* e = mean_.ptr<float>(y);
      const float* s = std_.ptr<float>(y);
      const float* iw = inv_std_.ptr<float>(y);
      const float* eerow = ee_.ptr<float>(y);
      uint8_t* out = classes->ptr<uint8_t>(y);
      for (int x = 0; x < size_.width; ++x) {
        float d2 = 0, ie = 0, emax = 0, imax = 0;
        const float ee = eerow[x];
        float iv[3];
        for (int c = 0; c < 3; ++c) {
          const float ic = in[3 * x + c] * inv_gain, ec = e[3 * x + c], w = iw[3 * x + c];
          iv[c] = ic;
          const float dc = (ic - ec) * w;
          d2 += dc * dc;
          ie += ic * ec * w * w;
          emax = std::max(emax, ec);
          imax = std::max(imax, ic);
        }
        uint8_t cls;
        if (d2 < 3.f * bg2 || (emax < dark && imax < dark)) {
          cls = kSilhouetteBackground;
        } else if (ee < 1e-6f) {
          cls = kSilhouetteForeground;
        } else {
          const float alpha = ie / ee;
          float cd2 = 0, cda = 0, en = 0;
          for (int c = 0; c < 3; ++c) {
            const float ec = e[3 * x + c];
            const float r = iv[c] - alpha * ec;
            const float rw = r / s[3 * x + c];
            cd2 += rw * rw;
            cda += r * r;
            en += ec * ec;
          }
          const bool chroma_changed = cd2 > 3.f * cs2 && cda > ca2 * std::max(en, 1.f);
          if (chroma_changed || alpha < lo || alpha > hi) cls = kSilhouetteForeground;
          else cls = kSilhouetteShadow;
        }
        out[x] = cls;
      }
    }
  } else {
    // The local statistics of I (mean, mean of I^2, mean of I*E over the
    // (2r+1)^2 window, border BORDER_REFLECT_101 as cv::boxFilter) are needed
    // only where the ratio test leaves a shadow candidate on a textured
    // background: typically a few percent of the pixels (the cast shadow and
    // the noise pixels just past bg_sigmas), so they are computed there,
    // directly, instead of three full-image box filters.
    const int r = o.ncc_radius, w = size_.width, h = size_.height;
    const float inv_area = 1.f / static_cast<float>((2 * r + 1) * (2 * r + 1));
    auto reflect = [](int i, int n) {
      if (n == 1) return 0;
      while (i < 0 || i >= n) i = i < 0 ? -i : 2 * n - 2 - i;
      return i;
    };
    const float min_std = static_cast<float>(o.ncc_min_std), ncc_min = static_cast<float>(o.ncc_min);
    for (int y = 0; y < h; ++y) {
      const uint8_t* in = image.ptr<uint8_t>(y);
      const float* e = mean_.ptr<float>(y);
      const float* s = std_.ptr<float>(y);
      const float* lme = mean_local_mean_.ptr<float>(y);
      const float* lse = mean_local_std_.ptr<float>(y);
      uint8_t* out = classes->ptr<uint8_t>(y);
      for (int x = 0; x < w; ++x) {
        const float iv = in[x] * inv_gain;
        const float d = (iv - e[x]) / s[x];
        uint8_t cls;
        if (d * d < bg2 || (e[x] < dark && iv < dark)) {
          cls = kSilhouetteBackground;
        } else {
          const float ratio = iv / std::max(e[x], 1.f);
          if (ratio < lo || ratio > hi) {
            cls = kSilhouetteForeground;
          } else if (lse[x] < min_std) {
            cls = kSilhouetteShadow;  // flat background: the ratio decides
          } else {
            float si_sum = 0, sii_sum = 0, sie_sum = 0;
            for (int dy = -r; dy <= r; ++dy) {
              const int yy = reflect(y + dy, h);
              const uint8_t* irow = image.ptr<uint8_t>(yy);
              const float* erow = mean_grey_.ptr<float>(yy);
              for (int dx = -r; dx <= r; ++dx) {
                const int xx = reflect(x + dx, w);
                const float v = irow[xx] * inv_gain;
                si_sum += v;
                sii_sum += v * v;
                sie_sum += v * erow[xx];
              }
            }
            const float lmi = si_sum * inv_area, lmii = sii_sum * inv_area, lmie = sie_sum * inv_area;
            const float vi = std::max(lmii - lmi * lmi, 0.f);
            const float si = std::sqrt(vi);
            // A shadow scales the texture by the ratio: expect si ~ ratio * lse.
            if (si < 0.25f * ratio * lse[x]) {
              cls = kSilhouetteForeground;  // texture gone
            } else {
              const float ncc = (lmie - lmi * lme[x]) / (si * lse[x]);
              cls = ncc >= ncc_min ? kSilhouetteShadow : kSilhouetteForeground;
            }
          }
        }
        out[x] = cls;
      }
    }
  }
  if (!ignore_.empty()) classes->setTo(kSilhouetteBackground, ignore_);
}

void BackgroundModel::Segment(const cv::Mat& image, cv::Mat* mask, cv::Mat* classes) const {
  cv::Mat local;
  cv::Mat* cls = classes ? classes : &local;
  Classify(image, cls);
  cv::Mat raw = (*cls == kSilhouetteForeground);
  CleanSilhouette(raw, options_, mask);
}

static cv::Mat Disk(int r) { return cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * r + 1, 2 * r + 1)); }

void CleanSilhouette(const cv::Mat& raw, const SilhouetteOptions& o, cv::Mat* mask) {
  CV_Assert(raw.type() == CV_8UC1);
  cv::Mat m = raw != 0;
  if (o.roi.area() > 0) {
    cv::Mat keep = cv::Mat::zeros(m.size(), CV_8UC1);
    const cv::Rect r = o.roi & cv::Rect(0, 0, m.cols, m.rows);
    keep(r).setTo(255);
    m &= keep;
  }
  if (o.open_radius_px > 0) cv::morphologyEx(m, m, cv::MORPH_OPEN, Disk(o.open_radius_px));
  if (o.close_radius_px > 0)
    cv::morphologyEx(m, m, cv::MORPH_CLOSE, Disk(o.close_radius_px), cv::Point(-1, -1), 1,
                     cv::BORDER_CONSTANT, cv::Scalar(0));
  KeepLargestBlobs(&m, o.max_blobs, o.min_blob_fraction, o.min_blob_area_px);
  if (o.fill_holes) FillHoles(&m, o.max_hole_area_px);
  *mask = m;
}

// Labelling and relabelling work only inside the bounding box of the
// non-zero pixels (the rest of the mask is background and stays so): the
// results are those of the whole image.
int KeepLargestBlobs(cv::Mat* mask, int max_blobs, double min_fraction, int min_area_px) {
  CV_Assert(mask->type() == CV_8UC1);
  const cv::Rect box = cv::boundingRect(*mask);
  if (box.area() == 0) return 0;
  cv::Mat sub = (*mask)(box);
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(sub, labels, stats, centroids, 8, CV_32S);
  std::vector<std::pair<int, int>> areas;  // (area, label)
  for (int i = 1; i < n; ++i) areas.push_back({stats.at<int>(i, cv::CC_STAT_AREA), i});
  std::sort(areas.rbegin(), areas.rend());
  std::vector<uint8_t> keep(n, 0);
  int kept = 0;
  for (size_t i = 0; i < areas.size() && kept < max_blobs; ++i) {
    if (areas[i].first < min_area_px) break;
    if (i > 0 && areas[i].first < min_fraction * areas[0].first) break;
    keep[areas[i].second] = 255;
    ++kept;
  }
  for (int y = 0; y < sub.rows; ++y) {
    const int* l = labels.ptr<int>(y);
    uint8_t* m = sub.ptr<uint8_t>(y);
    for (int x = 0; x < sub.cols; ++x) m[x] = keep[l[x]];
  }
  return kept;
}

// A hole lies inside the bounding box of the foreground: the search runs in
// that box grown by one pixel (clipped to the image), whose outer ring is
// background connected to the outside, so "touches the box's border" is
// "connected to the image border" and the result is that of the whole image.
void FillHoles(cv::Mat* mask, int max_area_px) {
  CV_Assert(mask->type() == CV_8UC1);
  const cv::Rect fg = cv::boundingRect(*mask);
  if (fg.area() == 0) return;
  const cv::Rect box = cv::Rect(fg.x - 1, fg.y - 1, fg.width + 2, fg.height + 2) & cv::Rect(0, 0, mask->cols, mask->rows);
  cv::Mat sub = (*mask)(box);
  cv::Mat inv = sub == 0;
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(inv, labels, stats, centroids, 4, CV_32S);
  std::vector<uint8_t> fill(n, 0);
  bool any = false;
  for (int i = 1; i < n; ++i) {
    const int x = stats.at<int>(i, cv::CC_STAT_LEFT), y = stats.at<int>(i, cv::CC_STAT_TOP);
    const int w = stats.at<int>(i, cv::CC_STAT_WIDTH), h = stats.at<int>(i, cv::CC_STAT_HEIGHT);
    const bool border = x == 0 || y == 0 || x + w == sub.cols || y + h == sub.rows;
    const int area = stats.at<int>(i, cv::CC_STAT_AREA);
    if (!border && (max_area_px == 0 || area <= max_area_px)) fill[i] = 1, any = true;
  }
  if (!any) return;
  for (int y = 0; y < sub.rows; ++y) {
    const int* l = labels.ptr<int>(y);
    uint8_t* m = sub.ptr<uint8_t>(y);
    for (int x = 0; x < sub.cols; ++x)
      if (fill[l[x]]) m[x] = 255;
  }
}

double MaskIoU(const cv::Mat& a, const cv::Mat& b) {
  CV_Assert(a.size() == b.size() && a.type() == CV_8UC1 && b.type() == CV_8UC1);
  const cv::Mat ma = a != 0, mb = b != 0;
  const int inter = cv::countNonZero(ma & mb);
  const int uni = cv::countNonZero(ma | mb);
  return uni == 0 ? 1.0 : static_cast<double>(inter) / uni;
}

int CountBlobs(const cv::Mat& mask, int min_area_px) {
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(mask != 0, labels, stats, centroids, 8, CV_32S);
  int count = 0;
  for (int i = 1; i < n; ++i)
    if (stats.at<int>(i, cv::CC_STAT_AREA) >= min_area_px) ++count;
  return count;
}

}  // namespace conetrack::tracker
