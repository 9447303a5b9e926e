// Survey pages: the protocol's items as an accessible form (Likert scales, choices, numbers, text), checked
// here before sending (required items, ranges, lengths) with the same rules the server applies, and the
// server's own per-item problems shown beside the items they name.
import type { ApiError } from "../api/client";
import type {
  Answers,
  AnswerValue,
  ChoiceItem,
  LikertItem,
  NumberItem,
  SurveyItem,
  SurveyPage,
  TextItem,
} from "../api/types";
import { h, paragraphs, uid } from "../ui/dom";

const AGREE_7 = [
  "Strongly disagree",
  "Disagree",
  "Somewhat disagree",
  "Neither agree nor disagree",
  "Somewhat agree",
  "Agree",
  "Strongly agree",
];
const AGREE_5 = ["Strongly disagree", "Disagree", "Neither agree nor disagree", "Agree", "Strongly agree"];

/** The label of every point of a Likert item: the usual agreement wording for 5 and 7 points, else numbers. */
export function likertLabels(item: Pick<LikertItem, "points" | "min_label" | "max_label">): string[] {
  const agreement = item.min_label === "Strongly disagree" && item.max_label === "Strongly agree";
  if (agreement && item.points === 7) return [...AGREE_7];
  if (agreement && item.points === 5) return [...AGREE_5];
  return Array.from({ length: item.points }, (_, index) => {
    if (index === 0) return `1 (${item.min_label})`;
    if (index === item.points - 1) return `${item.points} (${item.max_label})`;
    return String(index + 1);
  });
}

/** What a form control holds: a chosen value, typed text, or nothing. */
export type RawAnswers = Record<string, string | null>;

export interface Checked {
  answers: Answers;
  errors: Map<string, string>;
}

function formatNumber(value: number): string {
  return Number.isInteger(value) ? String(value) : String(Number(value.toFixed(6)));
}

function checkNumber(item: NumberItem, text: string): AnswerValue | string {
  const normalised = text.trim().replace(",", ".");
  if (!/^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$/.test(normalised)) return "Enter a number.";
  const value = Number(normalised);
  if (!Number.isFinite(value)) return "Enter a number.";
  if (item.integer && !Number.isInteger(value)) return "Enter a whole number.";
  if (value < item.min || value > item.max) {
    const unit = item.unit ? ` ${item.unit}` : "";
    return `Enter a number from ${formatNumber(item.min)} to ${formatNumber(item.max)}${unit}.`;
  }
  return value;
}

/** Answers to send and a message per item that cannot be sent yet (the server checks the same rules). */
export function checkAnswers(items: SurveyItem[], raw: RawAnswers): Checked {
  const answers: Answers = {};
  const errors = new Map<string, string>();
  for (const item of items) {
    const value = raw[item.id] ?? null;
    const empty = value === null || value.trim() === "";
    if (empty) {
      if (item.required) errors.set(item.id, item.kind === "text" ? "Please write an answer." : "Please answer this question.");
      continue;
    }
    switch (item.kind) {
      case "likert": {
        const point = Number(value);
        if (!Number.isInteger(point) || point < 1 || point > item.points) errors.set(item.id, "Please pick a point.");
        else answers[item.id] = point;
        break;
      }
      case "choice":
        if (!item.options.some((option) => option.value === value)) errors.set(item.id, "Please pick an option.");
        else answers[item.id] = value;
        break;
      case "number": {
        const result = checkNumber(item, value);
        if (typeof result === "number") answers[item.id] = result;
        else errors.set(item.id, String(result));
        break;
      }
      case "text":
        if (value.length > item.max_length) errors.set(item.id, `Please shorten this to ${item.max_length} characters.`);
        else answers[item.id] = value.trim();
        break;
    }
  }
  return { answers, errors };
}

interface Field {
  item: SurveyItem;
  element: HTMLElement;
  error: HTMLElement;
  read(): string | null;
  focus(): void;
  setInvalid(invalid: boolean): void;
}

function requiredNote(item: SurveyItem): HTMLElement {
  return item.required
    ? h("span", { class: "required" }, " (required)")
    : h("span", { class: "optional" }, " (optional)");
}

function radioField(item: LikertItem | ChoiceItem, choices: { value: string; label: string }[], scale: boolean): Field {
  const legendId = uid("legend");
  const errorId = uid("error");
  const error = h("p", { class: "field-error", id: errorId, hidden: true });
  const inputs = choices.map((choice) =>
    h("input", {
      type: "radio",
      name: item.id,
      value: choice.value,
      required: item.required,
      "aria-describedby": errorId,
    }),
  );
  const options = choices.map((choice, index) =>
    h("label", { class: scale ? "scale-point" : "choice" }, inputs[index] ?? null, h("span", {}, choice.label)),
  );
  const element = h(
    "fieldset",
    { class: `field ${scale ? "likert" : "choices"}`, "data-item": item.id, "aria-labelledby": legendId },
    h("legend", { id: legendId }, item.text, requiredNote(item)),
    h("div", { class: scale ? "scale" : "choice-list" }, ...options),
    error,
  );
  return {
    item,
    element,
    error,
    read: () => inputs.find((input) => input.checked)?.value ?? null,
    focus: () => (inputs.find((input) => input.checked) ?? inputs[0])?.focus(),
    setInvalid: (invalid) => {
      element.classList.toggle("invalid", invalid);
      for (const input of inputs) input.setAttribute("aria-invalid", String(invalid));
    },
  };
}

function numberField(item: NumberItem): Field {
  const inputId = uid("input");
  const hintId = uid("hint");
  const errorId = uid("error");
  const error = h("p", { class: "field-error", id: errorId, hidden: true });
  const unit = item.unit ? ` ${item.unit}` : "";
  const input = h("input", {
    id: inputId,
    name: item.id,
    type: "number",
    inputmode: item.integer ? "numeric" : "decimal",
    min: item.min,
    max: item.max,
    step: item.integer ? 1 : "any",
    required: item.required,
    "aria-describedby": `${hintId} ${errorId}`,
  });
  const element = h(
    "div",
    { class: "field number", "data-item": item.id },
    h("label", { for: inputId }, item.text, requiredNote(item)),
    h("div", { class: "number-row" }, input, item.unit ? h("span", { class: "unit", "aria-hidden": "true" }, item.unit) : null),
    h("p", { class: "hint", id: hintId }, `A number from ${formatNumber(item.min)} to ${formatNumber(item.max)}${unit}.`),
    error,
  );
  return {
    item,
    element,
    error,
    // A number input reports "" for text it cannot parse; the raw text is not readable, so say so.
    read: () => (input.value === "" && input.validity.badInput ? "not a number" : input.value),
    focus: () => input.focus(),
    setInvalid: (invalid) => input.setAttribute("aria-invalid", String(invalid)),
  };
}

function textField(item: TextItem): Field {
  const inputId = uid("input");
  const countId = uid("count");
  const errorId = uid("error");
  const error = h("p", { class: "field-error", id: errorId, hidden: true });
  const count = h("p", { class: "hint", id: countId }, `Up to ${item.max_length} characters.`);
  const input = h("textarea", {
    id: inputId,
    name: item.id,
    rows: 4,
    maxlength: item.max_length,
    required: item.required,
    "aria-describedby": `${countId} ${errorId}`,
  });
  input.addEventListener("input", () => {
    count.textContent = `${input.value.length} of ${item.max_length} characters.`;
  });
  const element = h(
    "div",
    { class: "field text", "data-item": item.id },
    h("label", { for: inputId }, item.text, requiredNote(item)),
    input,
    count,
    error,
  );
  return {
    item,
    element,
    error,
    read: () => input.value,
    focus: () => input.focus(),
    setInvalid: (invalid) => input.setAttribute("aria-invalid", String(invalid)),
  };
}

function fieldFor(item: SurveyItem): Field {
  switch (item.kind) {
    case "likert":
      return radioField(
        item,
        likertLabels(item).map((label, index) => ({ value: String(index + 1), label })),
        true,
      );
    case "choice":
      return radioField(item, item.options, false);
    case "number":
      return numberField(item);
    case "text":
      return textField(item);
  }
}

export interface SurveyForm {
  element: HTMLFormElement;
  /** Show the server's problems (a 422) beside their items; true when at least one named an item. */
  showServerProblems(error: ApiError): boolean;
}

/** The form of a survey page; ``submit`` gets checked answers only (it may throw to keep the form open). */
export function surveyForm(page: SurveyPage, submit: (answers: Answers) => Promise<void>): SurveyForm {
  const fields = page.items.map(fieldFor);
  const summary = h("div", { class: "form-summary", role: "alert", hidden: true, tabindex: -1 });
  const button = h("button", { type: "submit", class: "primary" }, "Continue");
  const form = h(
    "form",
    { class: "survey", novalidate: true, "aria-describedby": page.intro ? "survey-intro" : null },
    page.intro ? h("div", { id: "survey-intro", class: "intro" }, ...paragraphs(page.intro)) : null,
    summary,
    ...fields.map((field) => field.element),
    h("div", { class: "actions" }, button),
  );

  const show = (errors: Map<string, string>): void => {
    for (const field of fields) {
      const message = errors.get(field.item.id);
      field.error.textContent = message ?? "";
      field.error.hidden = message === undefined;
      field.setInvalid(message !== undefined);
    }
    const count = [...errors.keys()].filter((id) => fields.some((field) => field.item.id === id)).length;
    summary.hidden = count === 0;
    summary.textContent =
      count === 1 ? "One answer needs your attention." : `${count} answers need your attention.`;
  };

  form.addEventListener("submit", (event) => {
    event.preventDefault();
    if (button.disabled) return;
    const raw: RawAnswers = {};
    for (const field of fields) raw[field.item.id] = field.read();
    const { answers, errors } = checkAnswers(page.items, raw);
    show(errors);
    if (errors.size > 0) {
      fields.find((field) => errors.has(field.item.id))?.focus();
      return;
    }
    button.disabled = true;
    button.textContent = "Sending…";
    submit(answers).finally(() => {
      button.disabled = false;
      button.textContent = "Continue";
    });
  });

  return {
    element: form,
    showServerProblems(error) {
      const problems = error.problemsUnder("answers.");
      const known = new Map([...problems].filter(([id]) => fields.some((field) => field.item.id === id)));
      show(known);
      fields.find((field) => known.has(field.item.id))?.focus();
      return known.size > 0;
    },
  };
}
