# OpenCV ChArUco board on the flange (board=charuco): 12 x 9 squares of 30 mm with 22 mm
# 5x5 markers, about the default chessboard's size. Its frame is OpenCV's (origin at the outer
# corner of the squares, CharucoBoard.getChessboardCorners()), and row n of the DH table ends
# in it; the markers fix the corner order, so a partly hidden board is measurable.
type: charuco
squares: [12, 9]
square_m: 0.030
marker_m: 0.022
dictionary: DICT_5X5_100
legacy_pattern: false
margin_m: 0.02              # white border around the squares
thickness_m: 0.006          # plate thickness (the printed face is the board plane)
texels_per_square: 64       # texture resolution (a multiple of 8)
print_scale: 1.0            # sim: the printed pattern's size over square_m (a printer that
                            # scaled the page); the dataset keeps square_m
