# OpenCV DIS optical flow, ultrafast preset: the real-time default (about 1 ms a frame at 128x416 on one core).
# Flow is computed after any corruption, from the frames the model sees. See docs/flow.md.
_target_: fcndepth.flow.dis.DISFlow
# ultrafast | fast | medium
preset: ultrafast
# OpenCV threads (cv2.setNumThreads, process-wide); 1 avoids competing with PyTorch threads; null = leave as is.
num_threads: 1
# Frame pairs of a batch computed concurrently (Python threads, one DIS each; same flow); null = PyTorch's threads.
pair_workers: null
