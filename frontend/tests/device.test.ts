// Whether a device is touch-only: the connection check reports it and the drive's question words itself by it.
import { afterEach, describe, expect, it, vi } from "vitest";
import { isTouchOnly } from "../src/ui/device";

function device(touchPoints: number, finePointer: boolean): void {
  vi.stubGlobal("navigator", { ...navigator, maxTouchPoints: touchPoints });
  vi.stubGlobal("matchMedia", (query: string) => ({ matches: query === "(any-pointer: fine)" && finePointer }));
}

describe("isTouchOnly", () => {
  afterEach(() => vi.unstubAllGlobals());

  it("is a touch screen without a mouse or trackpad", () => {
    device(5, false);
    expect(isTouchOnly()).toBe(true);
  });

  it("is not a laptop with a touch screen, nor a desktop", () => {
    device(10, true);
    expect(isTouchOnly()).toBe(false);
    device(0, true);
    expect(isTouchOnly()).toBe(false);
  });
});
