import { beforeEach, describe, expect, it } from "vitest";
import { errorFrom } from "../src/api/client";
import type { Answers, NumberItem, SurveyItem } from "../src/api/types";
import { checkAnswers, likertLabels, surveyForm } from "../src/pages/survey";
import { BLOCK_SURVEY, FINAL_SURVEY, PRE_SURVEY } from "./fixtures";

const SPEED = PRE_SURVEY.items[2] as NumberItem;

describe("likertLabels", () => {
  it("names every point of the paper's 7-point agreement scale", () => {
    const labels = likertLabels({ points: 7, min_label: "Strongly disagree", max_label: "Strongly agree" });
    expect(labels).toHaveLength(7);
    expect(labels[4]).toBe("Somewhat agree"); // the attention check asks for point 5 by this name
    expect(labels[3]).toBe("Neither agree nor disagree");
  });

  it("uses numbers with the end labels for other scales", () => {
    expect(likertLabels({ points: 4, min_label: "Never", max_label: "Always" })).toEqual([
      "1 (Never)",
      "2",
      "3",
      "4 (Always)",
    ]);
    expect(likertLabels({ points: 5, min_label: "Strongly disagree", max_label: "Strongly agree" })[2]).toBe(
      "Neither agree nor disagree",
    );
  });
});

describe("checkAnswers", () => {
  it("requires every required item and sends nothing for an empty optional one", () => {
    const { answers, errors } = checkAnswers([...PRE_SURVEY.items, ...FINAL_SURVEY.items], {
      gender: null,
      preferred_lane: "2",
      preferred_speed_m_s: "  ",
      priority: "speed",
      comments: "",
    });
    expect([...errors.keys()]).toEqual(["gender", "preferred_speed_m_s"]);
    expect(answers).toEqual({ preferred_lane: "2", priority: "speed" });
  });

  it("checks numbers against their range, with the unit in the message", () => {
    expect(checkAnswers([SPEED], { preferred_speed_m_s: "19.5" }).errors.get("preferred_speed_m_s")).toBe(
      "Enter a number from 20 to 30 m/s.",
    );
    expect(checkAnswers([SPEED], { preferred_speed_m_s: "abc" }).errors.get("preferred_speed_m_s")).toBe(
      "Enter a number.",
    );
    expect(checkAnswers([SPEED], { preferred_speed_m_s: "24,5" }).answers).toEqual({ preferred_speed_m_s: 24.5 });
    expect(checkAnswers([SPEED], { preferred_speed_m_s: "30" }).answers).toEqual({ preferred_speed_m_s: 30 });
    const whole: SurveyItem = { ...SPEED, integer: true };
    expect(checkAnswers([whole], { preferred_speed_m_s: "25.5" }).errors.get("preferred_speed_m_s")).toBe(
      "Enter a whole number.",
    );
  });

  it("sends Likert points as integers and refuses points off the scale", () => {
    const item = BLOCK_SURVEY.items[0] as SurveyItem;
    expect(checkAnswers([item], { [item.id]: "7" }).answers).toEqual({ [item.id]: 7 });
    expect(checkAnswers([item], { [item.id]: "8" }).errors.has(item.id)).toBe(true);
  });

  it("refuses choices that are not options and text over the limit", () => {
    const gender = PRE_SURVEY.items[0] as SurveyItem;
    expect(checkAnswers([gender], { gender: "other" }).errors.get("gender")).toBe("Please pick an option.");
    const comments = FINAL_SURVEY.items[0] as SurveyItem;
    expect(checkAnswers([comments], { comments: "x".repeat(21) }).errors.get("comments")).toContain("20 characters");
    expect(checkAnswers([comments], { comments: "  fine  " }).answers).toEqual({ comments: "fine" });
  });
});

describe("surveyForm", () => {
  let sent: Answers[];
  const submit = async (answers: Answers) => {
    sent.push(answers);
  };

  beforeEach(() => {
    sent = [];
    document.body.replaceChildren();
  });

  function mount(page = PRE_SURVEY) {
    const form = surveyForm(page, submit);
    document.body.append(form.element);
    return form;
  }

  const submitForm = () => document.querySelector<HTMLButtonElement>("button[type=submit]")?.click();

  it("labels every input (a label, or a radio inside its label within a legended fieldset)", () => {
    mount(PRE_SURVEY);
    mount(BLOCK_SURVEY);
    mount(FINAL_SURVEY);
    const controls = [...document.querySelectorAll<HTMLInputElement | HTMLTextAreaElement>("input, textarea")];
    expect(controls.length).toBe(4 + 4 + 2 + 1 + 5 * 7 + 1);
    for (const control of controls) {
      const label = control.closest("label") ?? document.querySelector(`label[for="${control.id}"]`);
      expect(label?.textContent?.trim(), `${control.name} has a label`).toBeTruthy();
      if (control.type === "radio") expect(control.closest("fieldset")?.querySelector("legend")?.textContent).toBeTruthy();
    }
  });

  it("refuses to send with required answers missing, marks them and focuses the first", () => {
    mount();
    submitForm();
    expect(sent).toEqual([]);
    const invalid = [...document.querySelectorAll<HTMLElement>(".field")].filter(
      (field) => field.querySelector("[aria-invalid=true]") !== null,
    );
    expect(invalid.map((field) => field.dataset.item)).toEqual(["gender", "preferred_lane", "preferred_speed_m_s", "priority"]);
    expect(document.querySelector(".form-summary")?.textContent).toBe("4 answers need your attention.");
    const firstError = document.querySelector<HTMLElement>('[data-item="gender"] .field-error');
    expect(firstError?.hidden).toBe(false);
    expect(firstError?.textContent).toBe("Please answer this question.");
    expect(document.activeElement).toBe(document.querySelector('input[name="gender"]'));
    // The error is announced with the control: it is among the control's descriptions.
    const described = document.querySelector('input[name="gender"]')?.getAttribute("aria-describedby");
    expect(described).toBe(firstError?.id);
  });

  it("sends typed answers once everything required is answered", async () => {
    mount();
    document.querySelector<HTMLInputElement>('input[name="gender"][value="undisclosed"]')!.checked = true;
    document.querySelector<HTMLInputElement>('input[name="preferred_lane"][value="1"]')!.checked = true;
    document.querySelector<HTMLInputElement>('input[name="preferred_speed_m_s"]')!.value = "27.5";
    document.querySelector<HTMLInputElement>('input[name="priority"][value="lane"]')!.checked = true;
    submitForm();
    await Promise.resolve();
    expect(sent).toEqual([{ gender: "undisclosed", preferred_lane: "1", preferred_speed_m_s: 27.5, priority: "lane" }]);
    expect(document.querySelector(".form-summary")?.hasAttribute("hidden")).toBe(true);
  });

  it("clears an item's error once it is answered", () => {
    mount();
    submitForm();
    document.querySelector<HTMLInputElement>('input[name="gender"][value="male"]')!.checked = true;
    submitForm();
    expect(document.querySelector('[data-item="gender"] [aria-invalid=true]')).toBeNull();
    expect(document.querySelector(".form-summary")?.textContent).toBe("3 answers need your attention.");
  });

  it("sends the 7-point Likert page as points 1..7", async () => {
    mount(BLOCK_SURVEY);
    BLOCK_SURVEY.items.forEach((item, index) => {
      document.querySelector<HTMLInputElement>(`input[name="${item.id}"][value="${index + 2}"]`)!.checked = true;
    });
    submitForm();
    await Promise.resolve();
    expect(sent).toEqual([
      { important_points: 2, reasonable_options: 3, intelligent_questions: 4, adapted_well: 5, drove_well: 6 },
    ]);
  });

  it("shows the server's per-item problems beside their items", () => {
    const form = mount();
    const named = form.showServerProblems(
      errorFrom(422, {
        error: "invalid_answers",
        detail: "invalid answers",
        problems: [{ location: "answers.preferred_speed_m_s", message: "31 is outside 20..30", type: "invalid_answer" }],
      }),
    );
    expect(named).toBe(true);
    const error = document.querySelector<HTMLElement>('[data-item="preferred_speed_m_s"] .field-error');
    expect(error?.textContent).toBe("31 is outside 20..30");
    expect(document.activeElement).toBe(document.querySelector('input[name="preferred_speed_m_s"]'));
  });

  it("keeps the button disabled while an answer is being sent", async () => {
    let release: () => void = () => undefined;
    const form = surveyForm(FINAL_SURVEY, () => new Promise<void>((resolve) => (release = resolve)));
    document.body.append(form.element);
    const button = document.querySelector<HTMLButtonElement>("button[type=submit]")!;
    button.click();
    expect(button.disabled).toBe(true);
    release();
    await new Promise((resolve) => setTimeout(resolve, 0));
    expect(button.disabled).toBe(false);
  });
});
