// What kind of pointer this device has: the connection check reports it, and the drive's question words its
// instructions for it (a phone has neither a mouse to click nor arrow keys to press).

/** True on a touch screen without a fine pointer (mouse, trackpad): a phone or a tablet. */
export function isTouchOnly(): boolean {
  const fine = typeof window.matchMedia === "function" && window.matchMedia("(any-pointer: fine)").matches;
  return (navigator.maxTouchPoints ?? 0) > 0 && !fine;
}
