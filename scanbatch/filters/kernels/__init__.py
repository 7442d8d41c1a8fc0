"""What the filters share and are not filters themselves: numeric kernels (Wirth's median, the C library's float
trigonometry, beam pairs, beam angles, stamp arithmetic), ros/filters' multi-channel window filters, and the
frame-aware filters' common steps."""
