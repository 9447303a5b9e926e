// The instructions' picture of a question: a drawn (not captured) highway with the car, and the two options
// side by side as the drive view shows them, each with its plain-language label and its key.
import { ACTION_LABELS } from "../drive/labels";
import { h, svg } from "../ui/dom";

const ROAD = { x: 0, y: 0, width: 300, lane: 26, lanes: 4 };
// The drive's own colours (highway-env): your car green, the others light blue.
const EGO = "#32c800";
const OTHER = "#64c8ff";

function road(title: string, path: SVGElement[]): SVGSVGElement {
  const height = ROAD.lane * ROAD.lanes;
  const markings: SVGElement[] = [];
  for (let lane = 1; lane < ROAD.lanes; lane += 1) {
    markings.push(
      svg("line", {
        x1: 0,
        x2: ROAD.width,
        y1: lane * ROAD.lane,
        y2: lane * ROAD.lane,
        stroke: "#ffffff",
        "stroke-width": 2,
        "stroke-dasharray": "14 12",
      }),
    );
  }
  const car = (x: number, lane: number, fill: string) =>
    svg("rect", { x, y: lane * ROAD.lane + 6, width: 34, height: 14, rx: 3, fill, stroke: "#1b1b1b", "stroke-width": 1 });
  return svg(
    "svg",
    { viewBox: `0 0 ${ROAD.width} ${height}`, class: "road", "aria-hidden": "true", focusable: "false" },
    svg("title", {}, title),
    svg("rect", { x: 0, y: 0, width: ROAD.width, height, fill: "#646464" }),
    ...markings,
    svg("line", { x1: 0, x2: ROAD.width, y1: 1, y2: 1, stroke: "#ffffff", "stroke-width": 2 }),
    svg("line", { x1: 0, x2: ROAD.width, y1: height - 1, y2: height - 1, stroke: "#ffffff", "stroke-width": 2 }),
    car(190, 2, OTHER),
    car(250, 1, OTHER),
    car(60, 2, EGO),
    ...path,
  );
}

function option(side: "left" | "right", label: string, key: string, path: SVGElement[]): HTMLElement {
  return h(
    "div",
    { class: `picture-option picture-${side}` },
    road(label, path),
    h("p", { class: "picture-label" }, label),
    h("p", { class: "picture-key" }, h("kbd", {}, key), " or click"),
  );
}

/** A figure showing what a question looks like during a drive. */
export function queryPicture(): HTMLElement {
  const arrow = { stroke: "#f2b134", "stroke-width": 4, fill: "none", "stroke-linecap": "round" };
  const laneChange = [
    svg("path", { ...arrow, d: "M 98 65 C 130 65, 140 39, 176 39" }),
    svg("path", { ...arrow, d: "M 166 31 L 178 39 L 166 47" }),
  ];
  const slowDown = [
    svg("line", { ...arrow, x1: 98, y1: 65, x2: 126, y2: 65 }),
    svg("path", { ...arrow, d: "M 116 57 L 128 65 L 116 73" }),
    svg("line", { ...arrow, x1: 138, y1: 55, x2: 138, y2: 75, stroke: "#ffffff" }),
  ];
  return h(
    "figure",
    { class: "query-picture" },
    h(
      "div",
      {
        class: "picture-frame",
        role: "img",
        "aria-label":
          "Example question. The drive is paused and the car asks which you prefer. Left option: " +
          `${ACTION_LABELS.lane_left}, shown as a short clip of the green car (yours) moving one lane up. Right option: ` +
          `${ACTION_LABELS.slower}, shown as a clip of the green car staying in its lane behind a blue car. ` +
          "Press the left arrow key or click the left clip for the left option, the right arrow key or the right clip for the right one.",
      },
      h("p", { class: "picture-question" }, "Which do you prefer?"),
      h(
        "div",
        { class: "picture-options" },
        option("left", ACTION_LABELS.lane_left, "←", laneChange),
        option("right", ACTION_LABELS.slower, "→", slowDown),
      ),
    ),
    h(
      "figcaption",
      {},
      "What a question looks like: the drive pauses, each option plays as a short clip of what the green car " +
        "(yours) would do, and you pick the one you prefer. The drive continues right after your answer.",
    ),
  );
}
