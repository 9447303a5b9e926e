// Pictures of the drive: a frame's image decoded off the main path, and drawn onto a canvas that takes the
// picture's size (the stream, and each option's preview clip).

export type Picture = CanvasImageSource & { width: number; height: number };

export async function decodeImage(image: Blob): Promise<Picture> {
  if (typeof createImageBitmap === "function") return createImageBitmap(image);
  const url = URL.createObjectURL(image);
  try {
    const element = new Image();
    element.src = url;
    await element.decode();
    return element;
  } finally {
    URL.revokeObjectURL(url);
  }
}

export function draw(canvas: HTMLCanvasElement, picture: Picture): void {
  if (canvas.width !== picture.width || canvas.height !== picture.height) {
    canvas.width = picture.width;
    canvas.height = picture.height;
  }
  canvas.getContext("2d")?.drawImage(picture, 0, 0);
}
