// A countdown of whole seconds against the clock (not against timer callbacks, which drift or pause in
// background tabs): tick(n) for n = seconds, ..., 1, then done().

export interface Countdown {
  cancel(): void;
}

export interface CountdownClock {
  now(): number;
  setTimeout(callback: () => void, ms: number): number;
  clearTimeout(handle: number): void;
}

const browserClock: CountdownClock = {
  now: () => performance.now(),
  setTimeout: (callback, ms) => window.setTimeout(callback, ms),
  clearTimeout: (handle) => window.clearTimeout(handle),
};

export function countdown(
  seconds: number,
  tick: (remaining: number) => void,
  done: () => void,
  clock: CountdownClock = browserClock,
): Countdown {
  const end = clock.now() + seconds * 1000;
  let handle: number | null = null;
  let last: number | null = null;
  const step = (): void => {
    const left = end - clock.now();
    if (left <= 0) {
      handle = null;
      done();
      return;
    }
    const remaining = Math.ceil(left / 1000);
    if (remaining !== last) {
      last = remaining;
      tick(remaining);
    }
    handle = clock.setTimeout(step, Math.min(left - (remaining - 1) * 1000, 1000) + 5);
  };
  step();
  return {
    cancel() {
      if (handle !== null) clock.clearTimeout(handle);
      handle = null;
    },
  };
}
