# Which label of which public Kazuhito00 fork counts as which of our poses (tools/bench/kazuhito_forks.py).
# Mapped by the label's name only; a name that could mean two poses is left out, with the reason.
# This documents what was measured; the fetched rows themselves stay out of the repository
# (e.g. /tmp/forks/OWNER__REPO.csv, model/keypoint_classifier/keypoint.csv of the commit below).
# labels: the fork's keypoint_classifier_label.csv in order (row class id = position).
# poses: open_palm, fist, ok, thumbs_up, thumbs_down, point (any point_* direction), v_sign, three.
forks:
  Baron105/Hand-Gestures-on-Raspberry-Pi:
    commit: 42db34032fb7e25d51b1fc6264bb75996baba170
    labels: [thumbs_up, thumbs_down, closed_fist, open_palm, ok, victory, yo, call_me, pinch, pointing, horns]
    poses: {thumbs_up: thumbs_up, thumbs_down: thumbs_down, closed_fist: fist, open_palm: open_palm, ok: ok,
            victory: v_sign, pointing: point}
    left_out: {yo: not one of our poses, call_me: not one of our poses, pinch: not one of our poses,
               horns: not one of our poses}
  Bagavathisingh/Ai_Gesture_Recognizer:
    commit: e9253ec06fb5a9f74dfa5e679120f909b6c9e748
    labels: [Come Here, Thumbs Up, Thumbs Down, Hii, okay, punch, baba, what, welcome]
    poses: {Thumbs Up: thumbs_up, Thumbs Down: thumbs_down}
    left_out: {okay: "a word, not a hand shape ('okay' may be the OK ring or a thumbs-up)", punch: "a fist or a motion",
               Come Here: not one of our poses, Hii: not one of our poses, baba: not one of our poses,
               what: not one of our poses, welcome: not one of our poses}
  0Aditya-Singhal0/mediapipe-hand-gesture-recognition:
    commit: bfe6add3160de119c1438854c3b1b5b1c9c03f48
    labels: [Open, Close, Pointer, Thumbs Up]
    poses: {Thumbs Up: thumbs_up}
    left_out: {Open: Kazuhito00's own rows (measured by tools/bench/gestures.py), Close: the same,
               Pointer: the same}
  Anil-Nayak-2021/Hand-Gesture-Recognition:
    commit: a7eaaf4a7b368ec266e562671bc00d66c1826ada
    labels: [Open, Close, Pointer, OK, PEACE]
    poses: {OK: ok, PEACE: v_sign}
    left_out: {Open: the file opens with Kazuhito00's own rows (measured by tools/bench/gestures.py), Close: the same,
               Pointer: the same}
  DemonicAK/Hand_gesture_detection:  # held out: its rows were copied only after the clearance variant was chosen
    commit: 4599db4c82ed638b2fcb8a8fa3347f23d9bf7ee8
    labels: [Open (HI), Close, Pointer (move), perfect ( all ok), Peace Sign (Victory), Thumbs Up(all good)]
    poses: {Thumbs Up(all good): thumbs_up, Peace Sign (Victory): v_sign}
    left_out: {perfect ( all ok): "'perfect' names no one shape", Open (HI): not fetched, Close: not fetched,
               Pointer (move): not fetched}
