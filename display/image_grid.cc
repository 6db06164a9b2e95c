#include "display/image_grid.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>

#include "core/error.h"

namespace embody {
namespace {

constexpr int kLabelMarginPx = 4;

// Where an image of `size` lands in `cell`: the largest rectangle of its aspect, centred.
cv::Rect fitInCell(cv::Size size, const cv::Rect& cell) {
  const double scale = std::min(static_cast<double>(cell.width) / size.width,
                                static_cast<double>(cell.height) / size.height);
  const int width = std::clamp(static_cast<int>(std::lround(size.width * scale)), 1, cell.width);
  const int height = std::clamp(static_cast<int>(std::lround(size.height * scale)), 1, cell.height);
  return {cell.x + (cell.width - width) / 2, cell.y + (cell.height - height) / 2, width, height};
}

void drawLabel(cv::Mat& cell, std::string_view label, double scale) {
  if (label.empty()) return;
  const std::string text(label);
  int baseline = 0;
  const cv::Size text_size = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &baseline);
  const cv::Rect backing(0, 0, text_size.width + 2 * kLabelMarginPx,
                         text_size.height + baseline + 2 * kLabelMarginPx);
  // A dark backing keeps the label readable over any image.
  cv::rectangle(cell, backing & cv::Rect(0, 0, cell.cols, cell.rows), cv::Scalar(0, 0, 0),
                cv::FILLED);
  cv::putText(cell, text, {kLabelMarginPx, kLabelMarginPx + text_size.height},
              cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
}

}  // namespace

void ImageGridOptions::Check() const {
  if (cell_size.width < 1 || cell_size.height < 1) {
    throw Error("ImageGridOptions.cell_size must be positive, got " +
                std::to_string(cell_size.width) + "x" + std::to_string(cell_size.height));
  }
  if (columns < 1) {
    throw Error("ImageGridOptions.columns must be >= 1, got " + std::to_string(columns));
  }
  if (!(label_scale > 0)) {
    throw Error("ImageGridOptions.label_scale must be positive, got " +
                std::to_string(label_scale));
  }
}

void tileImages(std::span<const GridTile> tiles, const ImageGridOptions& options, cv::Mat& canvas) {
  options.Check();
  for (size_t i = 0; i < tiles.size(); ++i) {
    const cv::Mat& image = tiles[i].image;
    if (!image.empty() && image.type() != CV_8UC3 && image.type() != CV_8UC1) {
      throw Error("tileImages: tile " + std::to_string(i) + " (\"" + std::string(tiles[i].label) +
                  "\") must be CV_8UC3 (BGR) or CV_8UC1 (grey); got " +
                  cv::typeToString(image.type()));
    }
  }
  const int rows = static_cast<int>((tiles.size() + options.columns - 1) / options.columns);
  canvas.create(rows * options.cell_size.height, options.columns * options.cell_size.width,
                CV_8UC3);
  canvas.setTo(options.background_bgr);

  thread_local cv::Mat grey_scaled;  // grey images are scaled first, then made BGR
  for (size_t i = 0; i < tiles.size(); ++i) {
    const int column = static_cast<int>(i) % options.columns;
    const int row = static_cast<int>(i) / options.columns;
    const cv::Rect cell(column * options.cell_size.width, row * options.cell_size.height,
                        options.cell_size.width, options.cell_size.height);
    const cv::Mat& image = tiles[i].image;
    if (!image.empty()) {
      const cv::Rect fitted = fitInCell(image.size(), cell);
      // Writing into canvas regions of the right size and type does not reallocate.
      cv::Mat target = canvas(fitted);
      const int interpolation = fitted.width < image.cols ? cv::INTER_AREA : cv::INTER_LINEAR;
      if (image.type() == CV_8UC3) {
        cv::resize(image, target, target.size(), 0, 0, interpolation);
      } else {
        cv::resize(image, grey_scaled, target.size(), 0, 0, interpolation);
        cv::cvtColor(grey_scaled, target, cv::COLOR_GRAY2BGR);
      }
    }
    cv::Mat cell_pixels = canvas(cell);
    drawLabel(cell_pixels, tiles[i].label, options.label_scale);
  }
}

}  // namespace embody
