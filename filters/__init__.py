"""Image filters for light intensity and circle landmark detection (numpy and OpenCV only)."""
