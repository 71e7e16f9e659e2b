#include "frame_range.h"

#include <gtest/gtest.h>

using namespace sphfx;

TEST(FrameRange, ParsesFarmConventions) {
    EXPECT_EQ(parseFrameRange("1-5"), (std::vector<int>{1, 2, 3, 4, 5}));
    EXPECT_EQ(parseFrameRange("1-10x3"), (std::vector<int>{1, 4, 7, 10}));
    EXPECT_EQ(parseFrameRange("5,7,9-12"), (std::vector<int>{5, 7, 9, 10, 11, 12}));
    EXPECT_EQ(parseFrameRange(" 12 "), (std::vector<int>{12}));
    EXPECT_EQ(parseFrameRange("3,1,2-3"), (std::vector<int>{1, 2, 3}));  // sorted, unique
    EXPECT_EQ(parseFrameRange("1001-1003"), (std::vector<int>{1001, 1002, 1003}));
    EXPECT_EQ(parseFrameRange("-2-1"), (std::vector<int>{-2, -1, 0, 1}));
}

TEST(FrameRange, RejectsMalformed) {
    for (const char* bad : {"", " ", "10-1", "1-10x0", "a-b", "1,,2", "1-", "1-5x", "1.5", "1-5y2"})
        EXPECT_THROW(parseFrameRange(bad), std::invalid_argument) << "'" << bad << "'";
}

TEST(FrameRange, FormatsCompactly) {
    EXPECT_EQ(formatFrameList({1, 2, 3, 5, 7, 8}), "1-3,5,7-8");
    EXPECT_EQ(formatFrameList({}), "");
}

TEST(FramePattern, ExpandsHoudiniAndHashPadding) {
    EXPECT_EQ(expandFramePattern("p.$F4.vdb", 7), "p.0007.vdb");
    EXPECT_EQ(expandFramePattern("p.$F.vdb", 7), "p.7.vdb");
    EXPECT_EQ(expandFramePattern("p.####.vdb", 42), "p.0042.vdb");
    EXPECT_EQ(expandFramePattern("p.##.vdb", 1234), "p.1234.vdb");  // never truncated
    EXPECT_EQ(expandFramePattern("d$F2/p.$F4", 3), "d03/p.0003");
    EXPECT_TRUE(hasFrameToken("a.$F4.vdb"));
    EXPECT_TRUE(hasFrameToken("a.#.vdb"));
    EXPECT_FALSE(hasFrameToken("a.vdb"));
}
