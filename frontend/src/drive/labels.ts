// Plain-language names of the car's five actions (highway-env's meta-actions), as participants read them.
export const ACTION_LABELS = {
  lane_left: "Change to the left lane",
  idle: "Keep lane and speed",
  lane_right: "Change to the right lane",
  faster: "Speed up",
  slower: "Slow down",
} as const;

export type ActionName = keyof typeof ACTION_LABELS;
