#include "display/image_grid.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace embody {
namespace {

const cv::Vec3b kRed(0, 0, 255), kBlue(255, 0, 0);

ImageGridOptions smallCells() {
  ImageGridOptions options;
  options.cell_size = {100, 80};
  options.columns = 2;
  options.background_bgr = cv::Scalar(10, 20, 30);
  return options;
}

TEST(ImageGridTest, TilesRowByRowKeepingAspect) {
  const cv::Mat red(80, 100, CV_8UC3, cv::Scalar(kRed));
  const cv::Mat mask(40, 50, CV_8UC1, cv::Scalar(200));          // scaled up 2x
  const cv::Mat tall_blue(160, 80, CV_8UC3, cv::Scalar(kBlue));  // scaled to 40x80
  const GridTile tiles[] = {{red, ""}, {mask, ""}, {tall_blue, ""}};
  cv::Mat canvas;
  tileImages(tiles, smallCells(), canvas);

  ASSERT_EQ(canvas.type(), CV_8UC3);
  ASSERT_EQ(canvas.size(), cv::Size(200, 160));  // 2 columns, 2 rows
  EXPECT_EQ(canvas.at<cv::Vec3b>(40, 50), kRed);
  EXPECT_EQ(canvas.at<cv::Vec3b>(40, 150), cv::Vec3b(200, 200, 200));
  EXPECT_EQ(canvas.at<cv::Vec3b>(120, 50), kBlue);                   // centred: x 30..69
  EXPECT_EQ(canvas.at<cv::Vec3b>(120, 10), cv::Vec3b(10, 20, 30));   // beside it
  EXPECT_EQ(canvas.at<cv::Vec3b>(120, 150), cv::Vec3b(10, 20, 30));  // no fourth tile
}

TEST(ImageGridTest, LabelsAreDrawnInTheCellCorner) {
  const cv::Mat red(80, 100, CV_8UC3, cv::Scalar(kRed));
  cv::Mat unlabelled, labelled;
  const GridTile plain[] = {{red, ""}};
  const GridTile named[] = {{red, "mask"}};
  tileImages(plain, smallCells(), unlabelled);
  tileImages(named, smallCells(), labelled);
  const cv::Rect corner(0, 0, 40, 20);
  cv::Mat difference;
  cv::absdiff(unlabelled(corner), labelled(corner), difference);
  EXPECT_GT(cv::countNonZero(difference.reshape(1)), 50);
  // Away from the label the cells are the same.
  const cv::Rect below(0, 40, 100, 40);
  cv::absdiff(unlabelled(below), labelled(below), difference);
  EXPECT_EQ(cv::countNonZero(difference.reshape(1)), 0);
}

TEST(ImageGridTest, CanvasIsReusedAndEmptyTilesAreBlank) {
  const cv::Mat red(80, 100, CV_8UC3, cv::Scalar(kRed));
  const GridTile tiles[] = {{red, "camera"}, {cv::Mat(), "no mask"}};
  cv::Mat canvas;
  tileImages(tiles, smallCells(), canvas);
  const uchar* data = canvas.data;
  tileImages(tiles, smallCells(), canvas);
  EXPECT_EQ(canvas.data, data);
  EXPECT_EQ(canvas.size(), cv::Size(200, 80));
  EXPECT_EQ(canvas.at<cv::Vec3b>(60, 150), cv::Vec3b(10, 20, 30));
}

TEST(ImageGridTest, BadInputThrows) {
  cv::Mat canvas;
  const GridTile floats[] = {{cv::Mat(10, 10, CV_32FC1, 0.5f), "depth"}};
  try {
    tileImages(floats, smallCells(), canvas);
    FAIL() << "expected embody::Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("CV_32FC1"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("depth"), std::string::npos) << e.what();
  }
  ImageGridOptions options = smallCells();
  options.columns = 0;
  EXPECT_THROW(tileImages({}, options, canvas), Error);
  options = smallCells();
  options.cell_size = {0, 10};
  EXPECT_THROW(tileImages({}, options, canvas), Error);
}

}  // namespace
}  // namespace embody
