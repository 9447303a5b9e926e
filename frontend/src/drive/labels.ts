// Plain-language names of the car's five actions (highway-env's meta-actions), as participants read them.
export const ACTION_LABELS = {
  lane_left: "Change to the left lane",
  idle: "Keep lane and speed",
  lane_right: "Change to the right lane",
  faster: "Speed up",
  slower: "Slow down",
} as const;

export type ActionName = keyof typeof ACTION_LABELS;

const LANE_NAMES = ["the leftmost lane", "the second lane from the left", "the second lane from the right", "the rightmost lane"];

/** A lane index (0 = leftmost of the 4) in the pre-survey's words; other indices by number from the left. */
export function laneName(lane: number): string {
  return LANE_NAMES[lane] ?? `lane ${lane + 1} from the left`;
}

/** A speed [m/s] as participants stated theirs (whole m/s), with km/h for those who think in it. */
export function speedText(speedMS: number): string {
  return `${Math.round(speedMS)} m/s (${Math.round(speedMS * 3.6)} km/h)`;
}

/** Where an option's preview clip leaves the car, in one short sentence. */
export function outcomeText(outcome: { lane: number; speed_m_s: number; crashed: boolean }): string {
  const where = `After 1 s: ${laneName(outcome.lane)}, ${speedText(outcome.speed_m_s)}`;
  return outcome.crashed ? `${where}, crashes` : where;
}
